"""Cost-evaluation speed for the tuner: the compiled loop against the MuJoCo twin.

    python bench/tune_speed.py [--duration 60] [--repeats 20]

One LQIR-DG candidate on the regulation scenario: the compiled Gamma-model loop
(`identification.fastloop`, physics steps per second), the same with the per-candidate
sampled-loop design, and a MuJoCo closed-loop run; then the paper's budget
(15 ants x 10 000 iterations) extrapolated for one and two processes.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import quad3dof  # noqa: F401  first: one BLAS thread, as the CLI runs
import numpy as np

from quad3dof.control import designs, game, lqr
from quad3dof.tuning import fastdesign, fastloop, tune
from quad3dof.scenarios import loader, runner
from quad3dof.twin import model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    sc = loader.find("regulation")
    rig = model.build("nominal")
    plan = dataclasses.replace(sc.plan, duration_s=args.duration, record_poses=False)
    plant = fastloop.FastPlant.build(rig, plan)
    d = designs.design("lqir-dg", rig, plan.rate_hz)
    fastloop.cost(plant, d.controller.gains, d.controller._to_torque, 10.0)  # compile
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        c_fast = fastloop.cost(plant, d.controller.gains, d.controller._to_torque, 10.0)
    t_sim = (time.perf_counter() - t0) / args.repeats
    task = tune.Task("lqir-dg", ("regulation",), plan.rate_hz, "itse", args.duration, "fast")
    x = np.array([0.0, 2.3, 2.3, 0.0, 2.3, 2.3, 0.0, 1.6, 1.0, 0.3])
    tune.evaluate_fast(task, x)
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        tune.evaluate_fast(task, x)
    t_eval = (time.perf_counter() - t0) / args.repeats
    # the per-candidate design: compiled SDA against the scipy designs, interleaved
    w = tune.preset_from("lqir-dg", x)
    dm = designs.design_model(rig)
    chans = [lqr.augmented_discrete(ch, 1.0 / plan.rate_hz) for ch in dm.channels]
    t_c, t_s = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        fastdesign.gains(chans, [w.roll, w.pitch, w.yaw], w.r, w.r_d)
        t_c.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for ch, q in zip(dm.channels, (w.roll, w.pitch, w.yaw)):
            ad, bd = lqr.augmented_discrete(ch, 1.0 / plan.rate_hz)
            game.dlqir_dg(ad, bd, q, w.r, w.r_d)
        t_s.append(time.perf_counter() - t0)
    t_design_c, t_design_s = min(t_c), min(t_s)
    t0 = time.perf_counter()
    res = runner.run_scenario(sc, controller="lqir-dg", plan_changes={"duration_s": args.duration, "record_poses": False},
                              warn=None)
    t_mj = time.perf_counter() - t0
    c_mj = tune.run_cost(task, res)
    steps = plan.n_ticks() * 20
    budget = 15 * 10000
    print(f"{args.duration:g} s regulation, LQIR-DG twin preset")
    print(f"  compiled loop      {t_sim * 1e3:7.2f} ms per run  ({steps / t_sim / 1e6:.1f} M physics steps/s)  cost {c_fast:.5g}")
    print(f"  design, 3 channels {t_design_c * 1e6:7.1f} us compiled SDA, {t_design_s * 1e6:.0f} us scipy "
          f"(ratio {t_design_s / t_design_c:.0f}x)")
    print(f"  + sampled design   {t_eval * 1e3:7.2f} ms per candidate ({1 / t_eval:.0f} candidates/s)")
    print(f"  MuJoCo closed loop {t_mj * 1e3:7.1f} ms per run  cost {c_mj:.5g}  "
          f"(fast/MuJoCo - 1 = {c_fast / c_mj - 1:+.2%})")
    print(f"  paper budget {budget} candidates: {budget * t_eval / 60:.1f} min on one core, "
          f"{budget * t_eval / 120:.1f} min on two; MuJoCo alone {budget * t_mj / 3600:.1f} h on one core")


if __name__ == "__main__":
    main()
