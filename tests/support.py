"""Test support: paths and compiled variants cached per session (compiling costs ~50 ms)."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from quad3dof.core import paths
from quad3dof.twin import model

REPO = Path(__file__).resolve().parent.parent
SHARED = paths.shared_folder(REPO)  # $QUAD3DOF_SHARED, else ../shared beside this checkout


@functools.cache
def rig(variant: str = "nominal", free: tuple[str, ...] | None = None):
    return model.build(variant, free=free)

import pytest  # noqa: E402

def _lock_mismatches(lock: Path) -> list[str]:
    """The packages of `lock` (a requirements file with `name==version` pins and environment
    markers) whose installed version is not the pinned one, for this interpreter's markers."""
    import importlib.metadata
    import re

    from packaging.markers import Marker
    from packaging.version import Version

    out = []
    for line in lock.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.-]+)==([^ ;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$", line)
        if not m or (m.group(3) and not Marker(m.group(3)).evaluate()):
            continue
        try:
            have = importlib.metadata.version(m.group(1))
        except importlib.metadata.PackageNotFoundError:
            have = None
        if have is None or Version(have) != Version(m.group(2)):
            out.append(f"{m.group(1)} {have} (lock {m.group(2)})")
    return out


LOCK = REPO / "requirements-lock.txt"
#: where the documented figures were measured (docs/install.md): the same interpreter line and
#: platform, since a fit's last bits also follow the CPU's SIMD paths and the libm
MEASURED_ON = {"python": "3.11", "platform": "linux", "machine": "x86_64"}


def _platform_mismatches() -> list[str]:
    import platform
    import sys

    here = {"python": f"{sys.version_info[0]}.{sys.version_info[1]}", "platform": sys.platform,
            "machine": platform.machine()}
    return [f"{k} {here[k]} (figures: {v})" for k, v in MEASURED_ON.items() if here[k] != v]


#: every package of requirements-lock.txt is installed at its pinned version, on the platform the
#: figures were measured on: they must reproduce to their printed digit; otherwise within each
#: test's stated tolerance
LOCK_MISMATCHES = _lock_mismatches(LOCK) + _platform_mismatches()
LOCKED = not LOCK_MISMATCHES


def figure_matches(doc: str, got: float, tol: float, what: str) -> None:
    """A documented figure `doc` (as the page prints it) against a re-measured `got`: equal at the
    page's printed digits under the lock, else within `tol`."""
    text = doc.replace(" ", "")
    digits = len(text.split(".")[1]) if "." in text else 0
    if LOCKED:
        assert round(got, digits) == round(float(text), digits), \
            f"{what}: the docs say {doc}, the command gives {got:.{digits}f}"
    else:
        assert abs(got - float(text)) <= tol, (f"{what}: the docs say {doc}, the command gives {got} (unlocked: "
                                               f"{', '.join(LOCK_MISMATCHES[:4])}; tolerance {tol})")


def find(pattern: str, text: str, where: str, flags: int = 0):
    """`re.search` that names the page and the pattern when the text has changed."""
    import re

    m = re.search(pattern, text, flags)
    assert m, f"{where}: no match for {pattern!r}"
    return m

#: float64 machine epsilon, the unit of the rounding tolerances below
EPS = float(np.finfo(np.float64).eps)


def rounding_tolerance(steps: int, amplification: float = 1.0, roundings_per_step: float = 16.0) -> float:
    """Relative difference two correct float64 implementations of the same `steps`-step
    computation may show: each step's rounding (at most `roundings_per_step` units of EPS on a
    value: a few operations in sequence, a transcendental function at a few ulp, SIMD or FMA
    reordering) carried to the end, each grown at most `amplification` times by what follows it
    (the condition of the compared quantity: 1 for a stable sum, the growth of a small
    perturbation for an unstable simulation)."""
    return roundings_per_step * EPS * max(int(steps), 1) * max(float(amplification), 1.0)


def riccati_tolerance(solution) -> float:
    """Relative difference two correct Riccati solvers (Schur or other, SciPy's or SLICOT's) may
    show on a gain or solution: the O(n^3) roundings of the n-state solve, grown by the
    solution's condition number (a proxy of the equation's own condition)."""
    s = np.atleast_2d(np.asarray(solution, dtype=float))
    return rounding_tolerance(s.shape[0] ** 3, float(np.linalg.cond(s)))


#: tests that read ../shared (the rig's logs, the sample logs) skip with this reason without it
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"needs {SHARED} (rig-data, logs/sample)")


def pil_missing() -> str | None:
    """Why processor-in-the-loop cannot run here (the tool and the install line), or None."""
    from quad3dof.embedded import toolchain
    try:
        toolchain.host_compiler()
        toolchain.avr()
        toolchain.simavr_headers()
    except toolchain.MissingTool as exc:
        return f"PIL needs {exc.tool}: {toolchain.INSTALL_LINE}"
    return None


#: skips a test that runs the firmware on simavr, with the reason, when the toolchain is missing
needs_pil = pytest.mark.skipif(pil_missing() is not None, reason=pil_missing() or "")


def fil_missing() -> str | None:
    """Why the sketch cannot be built and run here (PIL's tools, the Arduino core, make), or None."""
    import shutil

    from quad3dof.embedded import toolchain
    why = pil_missing()
    if why is not None:
        return why
    try:
        toolchain.arduino_core()
    except toolchain.MissingTool as exc:
        return f"FIL needs {exc.tool}"
    return None if shutil.which("make") and shutil.which("avr-g++") else "FIL needs make and avr-g++"


#: skips a test that builds the sketch with the Arduino core (and runs it on simavr)
needs_fil = pytest.mark.skipif(fil_missing() is not None, reason=fil_missing() or "")


STEP_OUTPUTS = ("rpm", "rpm_unclipped", "torque_nm", "duty")


def same_step(a, b, outputs: tuple[str, ...] = STEP_OUTPUTS) -> bool:
    """Two steps of an exported chain (SIL, PIL, the float32 reference) equal bit for bit on these
    outputs (float32 arrays)."""
    return all(getattr(a, o).tobytes() == getattr(b, o).tobytes() for o in outputs)


#: the start of a stand-in harness script (a Python file run as the harness): its mode from
#: $FAKE_HARNESS; "crash" dies at once as simavr would
FAKE_HARNESS_HEAD = """#!{python}
import os, struct, sys
mode = os.environ["FAKE_HARNESS"]
out, inp = sys.stdout.buffer, sys.stdin.buffer
if mode == "crash":
    sys.stderr.write("simavr: core dumped\\n")
    sys.exit(3)
"""


def run_with_fake_harness(tmp_path, monkeypatch, capsys, body: str, mode: str, impl: str):
    """`run regulation --impl IMPL` (0.1 s) with the harness replaced by FAKE_HARNESS_HEAD + body in
    `mode`: (exit code, stderr lines, processes of the stand-in still running)."""
    import sys

    import psutil

    from quad3dof.cli import main
    from quad3dof.embedded import pil

    exe = tmp_path / "harness"
    exe.write_text((FAKE_HARNESS_HEAD + body).format(python=sys.executable))
    exe.chmod(0o755)
    monkeypatch.setattr(pil, "harness", lambda: exe)
    monkeypatch.setenv("FAKE_HARNESS", mode)
    capsys.readouterr()
    code = main(["run", "regulation", "--impl", impl, "--duration", "0.1", "--no-record", "--out",
                 str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    left = [p for p in psutil.Process().children(recursive=True) if str(exe) in " ".join(p.cmdline())]
    return code, err, left
