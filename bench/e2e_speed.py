"""End-to-end speed: the `run` command against raw mj_step over the same simulated time, as a ratio.

    python bench/e2e_speed.py [--long-s 210] [--short-s 10] [--repeats 5] [--scenario regulation]

Measures, interleaved in one run (the order rotates every repetition, so machine noise hits
all three alike):

- `python -m quad3dof run SCENARIO --duration LONG --no-record --out TMP` as a subprocess;
- the same at --duration SHORT (start-up, design, imports: what the difference cancels);
- raw stepping of the same model (`twin.model.build("nominal")`, rotors at the hover speed,
  level and at rest, one `mj_step(model, data, nstep)` call per controller tick, no Python
  per physics step) over LONG - SHORT seconds of simulated time, in this process;
- the same stepping with the rotor commands of the scenario's own run (recorded once before
  the timing, from its initial state): the physics of the run without the loop around it.
  A rig in motion costs MuJoCo more than one at rest (the friction-loss constraints take
  solver iterations), so this is the share of the ratio no Python can remove.

Prints the medians and the ratios (median LONG - median SHORT) / median raw: what one second
of simulated time costs end to end (loop, controller, metrics, CSV, summary) per second of
bare physics.  Both in wall time and in CPU time (user + system of the child process, and of
this process for the raw stepping): on a machine shared with other work the CPU time is the
steadier of the two, since time spent waiting for a core is not counted.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import mujoco

import numpy as np

from quad3dof.scenarios import loader, runner
from quad3dof.twin import loop, model
from quad3dof.twin.units import RPM_PER_RAD_S


def _children_cpu_s() -> float:
    """User + system time of the finished child processes so far [s]."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _command_s(scenario: str, duration_s: float, out: str) -> tuple[float, float]:
    """(wall, CPU) time of one `run` command [s]."""
    cmd = [sys.executable, "-m", "quad3dof", "run", scenario, "--duration", f"{duration_s:g}", "--no-record",
           "--out", out]
    c0, t0 = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - c0
    if done.returncode not in (0, 1):  # 1: the run finished and failed its expectations (still a full run)
        raise SystemExit(f"{' '.join(cmd)} exited {done.returncode}:\n{done.stderr}")
    return wall, cpu


def _raw_s(rig, sim_s: float, rate_hz: float) -> tuple[float, float]:
    """(wall, CPU) time of raw stepping over sim_s of simulated time, rotors at hover [s]."""
    plan = loop.RunPlan(duration_s=sim_s, rate_hz=rate_hz, record_poses=False)
    nstep = loop.steps_per_tick(rig.timestep_s, rate_hz)
    n_ticks = plan.n_ticks()
    data = loop.initial_data(rig, plan, rig.rotors.omega_mean_rpm)  # ctrl at the hover speed, rotors spinning
    m = rig.model
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(n_ticks):
        mujoco.mj_step(m, data, nstep)
    return time.perf_counter() - t0, time.process_time() - c0


def _replay_setup(rig, scenario: str, sim_s: float):
    """(plan, ctrl rows (n, nu)) of the scenario's run over sim_s: thrust b Omega^2 and spin Omega
    per tick, as the loop sets them."""
    sc = loader.find(scenario)
    res = runner.run_scenario(sc, plan_changes={"duration_s": sim_s, "record_poses": False}, warn=None)
    w = res.trajectory.omega_cmd_rpm / RPM_PER_RAD_S
    ctrl = np.zeros((len(w), rig.model.nu))
    ctrl[:, list(rig.thrust_act)] = rig.rotors.ctrl(w)
    ctrl[:, list(rig.drag_act)] = rig.rotors.drag_ctrl(w)
    ctrl[:, list(rig.spin_act)] = w
    return res.rig, dataclasses.replace(sc.plan, duration_s=sim_s, record_poses=False), ctrl


def _replay_s(rig, plan, ctrl) -> tuple[float, float]:
    """(wall, CPU) time of stepping the run's own rotor commands from its initial state [s]."""
    nstep = loop.steps_per_tick(rig.timestep_s, plan.rate_hz)
    data = loop.initial_data(rig, plan, rig.rotors.omega_mean_rpm)
    m, dctrl = rig.model, data.ctrl
    c0, t0 = time.process_time(), time.perf_counter()
    for row in ctrl:
        dctrl[:] = row
        mujoco.mj_step(m, data, nstep)
    return time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="regulation")
    ap.add_argument("--long-s", type=float, default=210.0, help="simulated time of the long run [s]")
    ap.add_argument("--short-s", type=float, default=10.0, help="simulated time of the short run [s]")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rate-hz", type=float, default=50.0, help="controller rate of the scenario [Hz]")
    args = ap.parse_args()
    if not 0 < args.short_s < args.long_s or args.repeats < 1:
        raise SystemExit("need 0 < --short-s < --long-s and --repeats >= 1")
    rig = model.build("nominal")
    sim_s = args.long_s - args.short_s
    run_rig, run_plan, run_ctrl = _replay_setup(rig, args.scenario, sim_s)
    times: dict[str, list[tuple[float, float]]] = {"long": [], "short": [], "raw": [], "replay": []}
    with tempfile.TemporaryDirectory() as tmp:
        jobs = {"long": lambda: _command_s(args.scenario, args.long_s, tmp),
                "short": lambda: _command_s(args.scenario, args.short_s, tmp),
                "raw": lambda: _raw_s(rig, sim_s, args.rate_hz),
                "replay": lambda: _replay_s(run_rig, run_plan, run_ctrl)}
        names = list(jobs)
        for r in range(args.repeats):
            for name in names[r % len(names):] + names[:r % len(names)]:
                times[name].append(jobs[name]())
    print(f"{args.scenario}: medians of {args.repeats} interleaved repeats, wall / CPU [s]")
    for j, clock in enumerate(("wall", "CPU")):
        med = {k: statistics.median(v[j] for v in vals) for k, vals in times.items()}
        per_rep = [(lg[j] - sh[j]) / rw[j] for lg, sh, rw in zip(times["long"], times["short"], times["raw"])]
        print(f"  {clock:4s}: run --duration {args.long_s:g} {med['long']:.3f}, --duration {args.short_s:g} "
              f"{med['short']:.3f}, raw mj_step over {sim_s:g} s {med['raw']:.3f}; end to end / raw = "
              f"{(med['long'] - med['short']) / med['raw']:.3f}x (median of the per-repeat ratios "
              f"{statistics.median(per_rep):.3f}x)")
        print(f"        raw with the run's own commands {med['replay']:.3f}; end to end / that = "
              f"{(med['long'] - med['short']) / med['replay']:.3f}x")

if __name__ == "__main__":
    main()
