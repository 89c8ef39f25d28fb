"""Time to a run's first tick, against importing MuJoCo and NumPy, as fresh processes.

    python bench/first_tick.py [--repeats 7] [--scenario regulation]

Each repetition starts, interleaved (the order alternates, so machine noise hits both alike):

- `python -c 'import mujoco, numpy'`, timed from the parent (start to exit);
- `quad3dof run SCENARIO --duration 0.04 --no-record` and the same with the recording, each in
  a child that wraps the runner's observer and prints the seconds from its first statement
  (before any import) to the end of the first tick; the interpreter's own start-up before
  that statement is `python -c pass`, timed from the parent, and is added.

Prints the medians (min-max) and the median first tick minus the median import: the target is
0.6 s (tests/test_startup.py lists what a run may have imported by then).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time

CHILD = """
import time
t0 = time.perf_counter()
import sys
from quad3dof.scenarios import runner
run_scenario, seen = runner.run_scenario, []

def observed(*args, **kwargs):
    def first(rows, live):
        if not seen:
            seen.append(time.perf_counter() - t0)
    return run_scenario(*args, **{**kwargs, "observer": first})

runner.run_scenario = observed
from quad3dof.cli import main
main(sys.argv[1:])
print(f"FIRST_TICK_S {seen[0]:.4f}")
"""
TARGET_S = 0.6


def _wall_s(code: str) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)
    return time.perf_counter() - t


def _first_tick_s(scenario: str, record: bool, out: str) -> float:
    """From the child's first statement to the end of its first tick [s]."""
    argv = ["run", scenario, "--duration", "0.04", "--out", out] + ([] if record else ["--no-record"])
    proc = subprocess.run([sys.executable, "-c", CHILD, *argv], capture_output=True, text=True)
    line = [x for x in proc.stdout.splitlines() if x.startswith("FIRST_TICK_S")]
    if not line:
        raise SystemExit(f"first_tick: the run printed no first tick (exit {proc.returncode}): {proc.stderr.strip()}")
    return float(line[0].split()[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--scenario", default="regulation")
    args = ap.parse_args()
    imp, start, plain, rec = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            order = (0, 1, 2, 3) if k % 2 == 0 else (3, 2, 1, 0)
            for which in order:
                if which == 0:
                    imp.append(_wall_s("import mujoco, numpy"))
                elif which == 1:
                    start.append(_wall_s("pass"))
                elif which == 2:
                    plain.append(_first_tick_s(args.scenario, False, tmp))
                else:
                    rec.append(_first_tick_s(args.scenario, True, tmp))
    startup = statistics.median(start)
    plain = [x + startup for x in plain]
    rec = [x + startup for x in rec]

    def fmt(xs: list[float]) -> str:
        return f"{statistics.median(xs):.3f} s ({min(xs):.3f}-{max(xs):.3f})"

    base = statistics.median(imp)
    print(f"import mujoco, numpy:           {fmt(imp)}")
    for name, xs in (("first tick, --no-record", plain), ("first tick, recording", rec)):
        print(f"{name + ':':31s} {fmt(xs)}; {statistics.median(xs) - base:+.3f} s after the import "
              f"(target {TARGET_S:g} s)")


if __name__ == "__main__":
    main()
