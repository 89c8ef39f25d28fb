"""Identification speed: the default `quad3dof identify` on the whole shared manifest, from generic
priors, as a user runs it (a fresh process each time, imports included).

    python bench/identify_speed.py [--repeats 3] [--manifest ../shared/rig-data/manifest.toml]

Runs `quad3dof identify --manifest M --validate none --out TMP.toml` --repeats times and prints,
per run, the wall time, the CPU time of the process and its children, and the stages' seconds the
rig file records (`[identification.stage_s]`); then the median wall time and the load average
(the machine is shared: read the CPU time beside the wall time).  The target is 60 s on 2 cores
(docs/performance.md quotes it).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from quad3dof.core import paths

TARGET_S = 60.0


def _run(manifest: str, out: Path) -> tuple[float, float, dict[str, float]]:
    cmd = [str(Path(sys.executable).with_name("quad3dof")), "identify", "--manifest", manifest, "--validate", "none",
           "--out", str(out)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"identify failed ({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    with out.open("rb") as f:
        stages = tomllib.load(f)["identification"]["stage_s"]
    return wall, cpu, {k: float(v) for k, v in stages.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--manifest", default=str(paths.shared_manifest(Path(__file__).resolve().parent.parent)))
    args = ap.parse_args()
    if not Path(args.manifest).is_file():
        raise SystemExit(f"{args.manifest}: no such manifest")
    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            wall, cpu, stages = _run(args.manifest, Path(tmp) / f"rig{k}.toml")
            walls.append(wall)
            print(f"run {k + 1}: wall {wall:5.1f} s, cpu {cpu:5.1f} s; "
                  + ", ".join(f"{name} {s:.1f} s" for name, s in stages.items()), flush=True)
    load = os.getloadavg()
    med = statistics.median(walls)
    print(f"median wall {med:.1f} s over {len(walls)} runs (target {TARGET_S:.0f} s: "
          f"{'met' if med <= TARGET_S else 'NOT met'}); load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"{os.cpu_count()} cores")


if __name__ == "__main__":
    main()
