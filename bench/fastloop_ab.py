"""The tuner's compiled loop: its speed against an earlier version of it, and both against MuJoCo.

    python bench/fastloop_ab.py [--rev REV] [--variant handbook] [--duration 60] [--repeats 30]
                                [--weights 15]

REV is a git revision whose `tuning/fastloop.py` is the earlier version (default: the version
before the file's last commit).  Speed: both kernels run the regulation scenario (--duration s)
with the LQIR-DG `twin` preset, interleaved, so that the machine's load weighs on both alike;
the best time of each and their ratio.  Agreement: the `twin` preset and --weights random
LQIR-DG weight sets (seed 3, the tuner's bounds) on regulation, tracking and disturbance at
their full length, each cost (ITSE + saturation penalty) on both kernels and on MuJoCo; for
the preset also the largest and the RMS attitude difference from MuJoCo.  An earlier version
that refuses the rig (before the identified rig's terms it took only b Omega^2 rotors, the
handbook variant) is left out.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import quad3dof  # noqa: F401  first: one BLAS thread, as the CLI runs
import numpy as np

from quad3dof.control import designs, lqr
from quad3dof.control.base import TorqueCommander
from quad3dof.scenarios import loader
from quad3dof.tuning import fastdesign, fastloop, tune
from quad3dof.twin import loop, metrics, model
from quad3dof.core.errors import InputError
from quad3dof.twin.mixer import Mixer

ROOT = Path(__file__).resolve().parent.parent
PENALTY = tune.SATURATION_PENALTY
SCENARIOS = ("regulation", "tracking", "disturbance")


def _earlier(rev: str | None, where: Path):
    if rev is None:
        revs = subprocess.run(["git", "log", "-2", "--format=%H", "--", "tuning/fastloop.py"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout.split()
        rev = revs[-1]
    src = subprocess.run(["git", "show", f"{rev}:tuning/fastloop.py"], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout
    path = where / "fastloop_earlier.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("fastloop_earlier", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fastloop_earlier"] = mod
    spec.loader.exec_module(mod)
    return rev, mod


def _plants(kernels: dict, rig, plan, free=model.AXES) -> dict:
    out = {}
    for k, mod in kernels.items():
        try:
            out[k] = (mod, mod.FastPlant.build(rig, plan, free=free))
        except InputError as exc:
            print(f"  ({k} kernel refuses {rig.variant}: {exc})")
    return out


def speed(kernels: dict, rig, duration_s: float, repeats: int) -> None:
    plan = dataclasses.replace(loader.find("regulation").plan, duration_s=duration_s, record_poses=False)
    d = designs.design("lqir-dg", rig, plan.rate_hz)
    gains, to_torque = d.controller.gains, d.controller._to_torque
    plants = _plants(kernels, rig, plan)
    costs = {k: mod.cost(plant, gains, to_torque, PENALTY) for k, (mod, plant) in plants.items()}  # compile
    best = {k: float("inf") for k in plants}
    for _ in range(repeats):
        for k, (mod, plant) in plants.items():
            t0 = time.perf_counter()
            mod.cost(plant, gains, to_torque, PENALTY)
            best[k] = min(best[k], time.perf_counter() - t0)
    steps = plan.n_ticks() * round(1.0 / (plan.rate_hz * rig.timestep_s))
    print(f"speed: {duration_s:g} s regulation on {rig.variant}, LQIR-DG twin preset, best of {repeats}")
    for k in plants:
        print(f"  {k:8s} {best[k] * 1e3:7.2f} ms per run ({steps / best[k] / 1e6:.1f} M physics steps/s)  "
              f"cost {costs[k]:.6g}")
    if len(plants) == 2:
        print(f"  current / earlier time {best['current'] / best['earlier']:.3f}; "
              f"cost {costs['current'] / costs['earlier'] - 1:+.3%}")


def agreement(kernels: dict, variant: str, n_weights: int) -> None:
    full = model.build(variant)
    dm = designs.design_model(full)
    chans = [lqr.augmented_discrete(ch, 0.02) for ch in dm.channels]
    _, bounds = tune.space("lqir-dg")
    lo, hi = np.array(bounds).T
    rng = np.random.default_rng(3)
    points = [lo + (hi - lo) * rng.random(len(lo)) for _ in range(n_weights)]
    print(f"agreement with MuJoCo on {variant}: cost (ITSE + {PENALTY:g} per saturated s), fast / MuJoCo - 1")
    for name in SCENARIOS:
        sc = loader.find(name)
        free = model.variant_spec(sc.variant).free
        plan = dataclasses.replace(sc.plan, record_poses=False)
        run_rig = full if len(free) == 3 else model.build(variant, free=free)
        plants = _plants(kernels, full, plan, free)
        rel: dict[str, list[float]] = {k: [] for k in plants}
        for x in [None, *points]:
            if x is None:
                d = designs.design("lqir-dg", full, plan.rate_hz)
                gains, to_torque = d.controller.gains, d.controller._to_torque
            else:
                w = tune.preset_from("lqir-dg", x)
                gains = fastdesign.gains(chans, [w.roll, w.pitch, w.yaw], w.r, w.r_d)
                if gains is None:
                    continue
                d = designs.design("lqir-dg", full, plan.rate_hz, weights=w)
                to_torque = dm.to_torque
            try:
                traj = loop.simulate(run_rig, plan, TorqueCommander(d.controller, Mixer(run_rig.rotors)))
            except loop.DivergedRun:
                continue
            twin = metrics.itse(traj) + PENALTY * metrics.saturation_depth_s(traj)
            fast = {k: mod.cost(plant, gains, to_torque, PENALTY) for k, (mod, plant) in plants.items()}
            if x is None:
                att = np.degrees(np.abs(fastloop.trajectory(plants["current"][1], gains, to_torque)[:, :3]
                                        - traj.state[:, :3]))
                print(f"  {name:11s} {plan.duration_s:4.0f} s preset: MuJoCo {twin:.5g}, "
                      + ", ".join(f"{k} {c:.5g} ({c / twin - 1:+.2%})" for k, c in fast.items())
                      + f"; attitude max {np.array2string(att.max(0), precision=3)} "
                      f"RMS {np.array2string(np.sqrt((att ** 2).mean(0)), precision=3)} deg")
            else:
                for k, c in fast.items():
                    rel[k].append(abs(c / twin - 1))
        for k, r in rel.items():
            if r:
                print(f"  {name:11s} {len(r)} random weights, {k:7s}: |fast / MuJoCo - 1| median {np.median(r):.2%}, "
                      f"90th percentile {np.quantile(r, 0.9):.2%}, largest {max(r):.2%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default=None)
    ap.add_argument("--variant", default="handbook")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--weights", type=int, default=15)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rev, earlier = _earlier(args.rev, Path(tmp))
        print(f"earlier = tuning/fastloop.py at {rev[:12]}")
        kernels = {"earlier": earlier, "current": fastloop}
        speed(kernels, model.build(args.variant), args.duration, args.repeats)
        agreement(kernels, args.variant, args.weights)


if __name__ == "__main__":
    main()
