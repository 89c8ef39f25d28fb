"""The project's `control/` folder never shadows python-control."""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys
from pathlib import Path

import control as ct

import quad3dof
from quad3dof.control import designs

from support import REPO


def _is_python_control(module) -> bool:
    return hasattr(module, "lqr") and hasattr(module, "dlqr") and Path(module.__file__).parent != REPO / "control"


def test_control_inside_the_project_is_python_control(nominal):
    """The margins (the project's one use of python-control) import python-control, not control/."""
    m = designs.margins(designs.design("lqir", nominal, 50.0))
    assert set(m) == {"roll", "pitch", "yaw"} and all(x.phase_margin_deg > 30 for x in m.values())
    assert sys.modules["control"] is ct
    assert _is_python_control(ct)
    assert ct.__name__ == "control"


def test_project_control_is_a_subpackage():
    import quad3dof.control as qc

    assert qc.__name__ == "quad3dof.control"
    assert not hasattr(qc, "ss") and not hasattr(qc, "tf")  # python-control API is not here


def test_repo_root_on_sys_path_still_gives_python_control():
    # what `python -m quad3dof` started in the repository root sees: cwd first on sys.path
    code = ("import sys, quad3dof.control.lqr, control; "
            "assert hasattr(control, 'dlqr'), control.__file__; print(control.__file__)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert Path(out.stdout.strip()).parent != REPO / "control"


def test_python_m_quad3dof_from_repo_root():
    out = subprocess.run([sys.executable, "-m", "quad3dof", "list"], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "lqir" in out.stdout and "regulation" in out.stdout


def test_console_script_runs():
    exe = Path(sys.executable).parent / "quad3dof"
    assert exe.exists()
    out = subprocess.run([str(exe), "--version"], capture_output=True, text=True, env={**os.environ})
    assert out.returncode == 0 and quad3dof.__version__ in out.stdout


def test_install_has_no_top_level_control_package():
    """The installed distribution's RECORD puts everything under quad3dof/ (or only the
    editable hook), never a top-level control/ (python-control owns that name)."""
    dists = [d for d in importlib.metadata.distributions(name="quad3dof") if str(d._path).endswith(".dist-info")]
    assert dists, "quad3dof is not installed"
    for dist in dists:
        files = [str(f) for f in dist.files or []]
        assert files
        assert not any(f.startswith("control/") for f in files)
        assert all(f.startswith(("quad3dof/", "quad3dof-", "__editable__", "__pycache__/__editable__", "../")) for f in files), files


def test_the_lock_pins_every_dependency_within_the_projects_ranges():
    """requirements-lock.txt pins each dependency of pyproject.toml (every extra too) and the
    build backend, at a version the declared range allows, with hashes; its header's command is
    the one docs/install.md gives to regenerate it."""
    import re
    import tomllib

    from packaging.requirements import Requirement

    lock = (REPO / "requirements-lock.txt").read_text()
    pins: dict[str, list[str]] = {}
    for m in re.finditer(r"^([A-Za-z0-9_.-]+)==([^ ;\\]+)", lock, re.M):
        pins.setdefault(m.group(1).lower().replace("_", "-"), []).append(m.group(2))
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    wanted = list(project["project"]["dependencies"]) + [r for extra in project["project"]["optional-dependencies"].values()
                                                          for r in extra]
    wanted += project["build-system"]["requires"]
    for spec in map(Requirement, wanted):
        name = spec.name.lower().replace("_", "-")
        assert name in pins, f"{spec} is not in requirements-lock.txt"
        assert all(spec.specifier.contains(v, prereleases=True) for v in pins[name]), (str(spec), pins[name])
    blocks = re.findall(r"^([A-Za-z0-9_.-]+==.*?)(?=^[A-Za-z0-9_.-]+==|\Z)", lock, re.M | re.S)
    assert blocks and all("--hash=sha256:" in b for b in blocks)
    header = re.search(r"^#\s+(uv pip compile .*)$", lock, re.M).group(1)
    install = re.sub(r"\\\n\s*", "", (REPO / "docs" / "install.md").read_text())
    assert " ".join(header.split()) in " ".join(install.split()), header


def test_the_install_pages_versions_are_the_locks():
    """docs/install.md's table of the versions the figures were measured on is the lock's pins."""
    import re

    lock = dict(re.findall(r"^([A-Za-z0-9_.-]+)==([^ ;\\]+)", (REPO / "requirements-lock.txt").read_text(), re.M))
    page = (REPO / "docs" / "install.md").read_text()
    rows = re.findall(r"^\| ([a-z-]+)(?: \([^)]*\))? \| ([\d.]+)", page, re.M)
    assert len(rows) >= 8, rows
    for name, version in rows:
        assert lock.get(name) == version, (name, version, lock.get(name))
