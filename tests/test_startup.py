"""The command line answers at once: --help, --version, list and the refusal of a bad name,
number or missing file import none of the simulation's heavy packages."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("numpy", "mujoco", "scipy", "control", "rerun", "trimesh", "numba", "matplotlib")
PROBE = """
import sys
from quad3dof.cli import main
code = main(sys.argv[1:])
heavy = sorted(m for m in {heavy!r} if m in sys.modules)
print("HEAVY", ",".join(heavy))
sys.exit(code)
"""


@pytest.mark.parametrize("argv,code", [
    (["--help"], 0), (["--version"], 0), (["list"], 0), (["run", "--help"], 0),
    (["run", "nosuch"], 2),                                  # a name
    (["run", "regulation", "--rate", "abc"], 2),             # a number
    (["run", "regulation", "--rate", "33"], 2),              # a rate that does not divide the physics rate
    (["run", "regulation", "--controller", "nope"], 2),      # a choice
    (["replay", "/nonexistent/log.csv"], 2),                 # a missing file
    (["faults", "--seed", "-1"], 2),
    (["faults", "--fault", "rotor-explodes"], 2),           # a fault kind
])
def test_fast_paths_import_nothing_heavy(argv, code):
    proc = subprocess.run([sys.executable, "-c", PROBE.format(heavy=HEAVY), *argv], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == code, proc.stderr
    line = [x for x in proc.stdout.splitlines() if x.startswith("HEAVY")]
    assert line == ["HEAVY "], (argv, line)
    if code == 2:
        assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("quad3dof: error: ")


#: what a run may have imported when its first tick ends: the simulation (MuJoCo, NumPy), SciPy's
#: linear algebra (the Riccati solvers of the design), TOML writing and the standard library
RUN_MAY_IMPORT = {"mujoco", "numpy", "scipy", "tomli_w", "quad3dof", "glfw", "cython_runtime"}
SCIPY_MAY_IMPORT = {"scipy.linalg"}


def _scipy_parts_of(parts: set[str]) -> set[str]:
    """The SciPy subpackages that importing `parts` loads by itself (scipy.linalg brings
    scipy.sparse on SciPy 1.14, not on 1.17): theirs, not the project's."""
    code = f"import sys; import {', '.join(sorted(parts))}; print(','.join(sorted(sys.modules)))"
    mods = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    return {m for m in mods.split(",") if m.startswith("scipy.") and m.count(".") == 1}
FIRST_TICK = """
import sys
from quad3dof.scenarios import runner
run_scenario, seen = runner.run_scenario, []

def observed(*args, **kwargs):
    theirs = kwargs.get("observer")

    def first(rows, live):
        if not seen:
            seen.append(sorted(sys.modules))
        if theirs is not None:
            theirs(rows, live)
    return run_scenario(*args, **{**kwargs, "observer": first})

runner.run_scenario = observed
from quad3dof.cli import main
code = main(sys.argv[1:])
print("MODULES", ",".join(seen[0]))
sys.exit(code)
"""


@pytest.mark.parametrize("record", [False, True], ids=["no-record", "record"])
def test_a_run_reaches_its_first_tick_on_the_simulations_modules(tmp_path, record):
    """Rerun, trimesh, python-control, matplotlib, SciPy's signal/optimize/stats, numba and the
    identification load after the first tick or not at all (docs/performance.md times the
    first tick)."""
    argv = ["run", "regulation", "--duration", "0.04", "--out", str(tmp_path)] + ([] if record else ["--no-record"])
    proc = subprocess.run([sys.executable, "-c", FIRST_TICK, *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode in (0, 1), proc.stderr  # 0.04 s cannot meet the settling criteria
    mods = [x for x in proc.stdout.splitlines() if x.startswith("MODULES ")][0].split(" ", 1)[1].split(",")
    outside = {m.split(".")[0] for m in mods} - set(sys.stdlib_module_names)
    outside = {m for m in outside if not m.startswith("_")}  # C extensions' and interpreter's own helpers
    assert outside <= RUN_MAY_IMPORT, sorted(outside - RUN_MAY_IMPORT)
    scipy_parts = {m for m in mods if m.startswith("scipy.") and m.count(".") == 1 and not m.split(".")[1][0] == "_"}
    assert scipy_parts - {"scipy.version"} <= SCIPY_MAY_IMPORT | _scipy_parts_of(SCIPY_MAY_IMPORT), sorted(scipy_parts)
    assert not [m for m in mods if m.startswith("quad3dof.identification") or m.startswith("quad3dof.tuning")]
    assert (tmp_path / "regulation.rrd").exists() == record and (tmp_path / "regulation.json").exists()
