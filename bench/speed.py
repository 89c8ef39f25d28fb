"""Loop speed: raw mj_step against the twin's closed loop, in one process, as ratios.

    python bench/speed.py [--sim-s 100] [--repeats 5]

Prints the best of N interleaved repeats of: raw stepping of the nominal model over the simulated
time (one mj_step call per tick of nstep steps, no Python per step), the closed loop
(LQIR at 50 Hz, AHRS noise, mixer, clipping, checks) with recording off, the closed loop
keeping body poses, and the same plus writing the .rrd.  Ratios are to raw stepping.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import mujoco

from quad3dof.cli import recording
from quad3dof.control import designs
from quad3dof.control.base import TorqueCommander
from quad3dof.twin import loop, model
from quad3dof.twin.mixer import Mixer


def _best_interleaved(fns, repeats: int) -> list[float]:
    """Best time of each function, the functions run in turn so machine noise hits all alike."""
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=100.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rig = model.build("nominal")
    plan = loop.RunPlan(duration_s=args.sim_s, attitude0_deg=(10.0, -8.0, 20.0), seed=1, record_poses=False)
    nstep = loop.steps_per_tick(rig.timestep_s, plan.rate_hz)
    n_ticks = plan.n_ticks()
    ctl = designs.make("lqir", rig, plan.rate_hz)
    commander = TorqueCommander(ctl, Mixer(rig.rotors))

    def raw():
        data = loop.initial_data(rig, plan, rig.rotors.omega_mean_rpm)
        for _ in range(n_ticks):
            mujoco.mj_step(rig.model, data, nstep)

    def closed():
        loop.simulate(rig, plan, commander)

    posed = dataclasses.replace(plan, record_poses=True)

    def closed_poses():
        loop.simulate(rig, posed, commander)

    tmp = Path(tempfile.mkdtemp())

    def closed_recorded():
        traj = loop.simulate(rig, posed, commander)
        recording.write(tmp / "bench.rrd", rig, traj, "bench", 1)

    traj = loop.simulate(rig, posed, commander)

    def write_only():
        recording.write(tmp / "bench.rrd", rig, traj, "bench", 1)

    t_raw, t_closed, t_poses, t_rec, t_write = _best_interleaved(
        [raw, closed, closed_poses, closed_recorded, write_only], args.repeats)
    steps = n_ticks * nstep
    print(f"simulated {args.sim_s:g} s = {steps} physics steps, {n_ticks} ticks at {plan.rate_hz:g} Hz "
          f"(best of {args.repeats})")
    print(f"  raw mj_step            {t_raw:7.3f} s  {steps / t_raw / 1e3:7.0f} k steps/s  {args.sim_s / t_raw:6.0f}x real time")
    print(f"  closed loop, no record {t_closed:7.3f} s  ratio {t_closed / t_raw:5.2f}  "
          f"{(t_closed - t_raw) / n_ticks * 1e6:5.1f} us/tick above raw")
    print(f"  closed loop + poses    {t_poses:7.3f} s  ratio {t_poses / t_raw:5.2f}")
    print(f"  closed loop + .rrd     {t_rec:7.3f} s  ratio {t_rec / t_raw:5.2f}  "
          f"(recording adds {100 * (t_rec - t_closed) / t_closed:.0f} % to the closed loop)")
    print(f"  .rrd write alone       {t_write:7.3f} s  = {100 * t_write / t_closed:.0f} % of the closed loop; "
          f"pose capture {100 * (t_poses - t_closed) / t_closed:+.0f} %")


if __name__ == "__main__":
    main()
