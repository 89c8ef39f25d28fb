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
