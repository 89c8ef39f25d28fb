"""Identification speed: the compiled Gamma-model simulation against the numpy reference.

    python bench/identify_speed.py [--repeats 20] [--fits 1] [--no-cli] [--no-full]

In one process, on the shared rig logs (shared/rig-data/manifest.toml):

1. `model.simulate` (compiled, `identification.fastsim`) and `model.simulate_reference`
   (numpy, a Python loop over rows) timed interleaved on the batches the fit evaluates: the
   Jacobian batch (1 + parameters sets) of the 15 single-axis open-loop runs and of all
   open-loop runs cut into 0.5 s pieces (`--horizon 0.5`); compiled serial and parallel too,
   and only the trajectories the fit's Jacobian simulates (each parameter on the logs it
   can move, `model.acts_on`).
2. `fit.identify` end to end, extras cg and coulomb, on the 15 single-axis runs and on all
   open-loop runs (0.5 s horizon), with the reference simulation and residuals of every
   trajectory (the code before the compiled simulation) and with the compiled one, interleaved, and how far
   apart the fitted values are; all open-loop runs without a horizon (the whole replays)
   with the compiled simulation only (--no-full skips it).
3. The CLI's wall time for the same commands, and what of it is not the fit (--no-cli skips).

Timings are medians (simulate) or single runs (fits) on a shared machine: read the ratios.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import quad3dof  # noqa: F401  first: one BLAS thread, as the CLI runs
import numpy as np

from quad3dof.identification import fastsim, fit, manifest, params
from quad3dof.identification import model as im
from quad3dof.twin import linear, model

REPO = Path(__file__).resolve().parent.parent
MANIFEST = REPO.parent / "shared" / "rig-data" / "manifest.toml"
SINGLE = "*OpenLoop/*/Scenario_*"
EXTRAS = ("cg", "coulomb")


def _start():
    rig = model.build("nominal")
    g0 = linear.rig_gamma(rig)
    values = im.default_values(g0)
    values.update({"b": rig.rotors.b, "d": rig.rotors.d, "d_cg": rig.rotors.d_cg})
    return g0, values


def _param_sets(values: dict, n: int, rng) -> dict:
    P = {k: np.full(n, v) for k, v in values.items() if k in fastsim.PARAM_NAMES}
    for k in ("G3", "G8", "G11"):
        P[k] = P[k] * rng.uniform(0.8, 1.2, n)
    P.update(k_roll=rng.uniform(-3, 3, n), k_pitch=rng.uniform(-3, 3, n), f_roll=rng.uniform(0, 1, n),
             f_pitch=rng.uniform(0, 1, n), f_yaw=rng.uniform(0, 1, n))
    return P


def _median_ms(ts: list[float]) -> float:
    return 1e3 * float(np.median(ts))


def bench_simulate(batches: dict, values: dict, repeats: int) -> None:
    rng = np.random.default_rng(1)
    c = im.Constants()
    print("simulate, one Jacobian batch (median of interleaved repeats):")
    for name, (batch, names) in batches.items():
        nb = 1 + len(names)
        P = _param_sets(values, nb, rng)
        # the pairs the fit's Jacobian simulates: the base set on every log, each perturbed
        # parameter on the logs it can move
        active = np.vstack([np.ones((1, len(batch.logs)), dtype=bool),
                            [[im.acts_on(n, lg.free) for lg in batch.logs] for n in names]])
        ways = {"numpy reference": lambda: im.simulate_reference(batch, P, c),
                "compiled": lambda: im.simulate(batch, P, c),
                "compiled, window only": lambda: im.simulate(batch, P, c, window_only=True),
                "compiled parallel, window only": lambda: im.simulate(batch, P, c, window_only=True, parallel=True),
                "compiled, window only, moved logs": lambda: im.simulate(batch, P, c, window_only=True, active=active)}
        for f in ways.values():  # compile / load the cache
            f()
        ts = {k: [] for k in ways}
        for _ in range(repeats):
            for k, f in ways.items():
                t0 = time.perf_counter()
                f()
                ts[k].append(time.perf_counter() - t0)
        base = _median_ms(ts["numpy reference"])
        print(f"  {name}: B={nb} x L={len(batch.n)} logs, {int(np.sum(batch.n))} window rows, "
              f"{batch.omega_rad_s.shape[1]} padded rows per log; {int(active.sum())} of {active.size} "
              "trajectories moved by their parameter")
        for k in ways:
            m = _median_ms(ts[k])
            print(f"    {k:35s} {m:9.2f} ms   x{base / m:6.1f}")


_TARGETS = fit.Targets


class _OldTargets:
    """The fit's residuals before the gather: `fit._residuals` per evaluation."""

    def __init__(self, batch):
        self.batch = batch
        self.log_of = _TARGETS.of(batch).log_of

    @classmethod
    def of(cls, batch):
        return cls(batch)

    def residuals(self, traj):
        return np.nan_to_num(fit._residuals(self.batch, traj), nan=10.0)


def _identify(lgs, g0, values, horizon, reference: bool):
    init = {k: v for k, v in values.items() if k not in g0.as_dict()}
    fast_sim, fast_targets = im.simulate, fit.Targets
    if reference:
        im.simulate = lambda batch, P, c, window_only=False, parallel=False, active=None: im.simulate_reference(
            batch, P, c)  # every trajectory, as before
        fit.Targets = _OldTargets
    try:
        t0 = time.perf_counter()
        try:
            res = fit.identify(lgs, im.gamma_of(values), extras=EXTRAS, constants=params.constants(values),
                               horizon_s=horizon, initial=init)
        except fit.FitError as exc:
            res = exc
        return res, time.perf_counter() - t0
    finally:
        im.simulate, fit.Targets = fast_sim, fast_targets


def bench_fits(cases: dict, g0, values, fits: int) -> None:
    print("identify end to end (fit.identify, extras cg,coulomb; logs already read):")
    _identify(cases[next(iter(cases))][0], g0, values, cases[next(iter(cases))][1], False)  # numba cache load
    for name, (lgs, horizon) in cases.items():
        t = {True: [], False: []}
        res = {}
        for _ in range(fits):
            for reference in (True, False):
                res[reference], dt = _identify(lgs, g0, values, horizon, reference)
                t[reference].append(dt)
        r, f = res[True], res[False]
        tr, tf = min(t[True]), min(t[False])
        print(f"  {name}: reference {tr:6.2f} s ({r.nfev} evaluations)   compiled {tf:6.2f} s "
              f"({f.nfev} evaluations)   x{tr / tf:5.1f}")
        print(f"    cost {r.cost:.12g} vs {f.cost:.12g}; fitted values, relative difference (and in units of the 95 % interval):")
        for p, q in zip(r.parameters, f.parameters):
            rel = abs(q.value - p.value) / max(abs(p.value), 1e-300)
            ci = abs(q.value - p.value) / p.ci95 if p.ci95 > 0 else float("nan")
            print(f"      {p.name:9s} {p.value: .9g}  {rel:8.1e}  ({ci:.1e} ci95){'  at a bound' if p.at_bound else ''}")


def bench_full(lgs, g0, values) -> None:
    res, dt = _identify(lgs, g0, values, None, False)
    what = f"{res.nfev} evaluations" if isinstance(res, fit.FitResult) else f"FitError: {res}"
    print(f"  all open-loop runs, whole replays (no horizon), compiled: {dt:.2f} s ({what})")


def bench_cli() -> None:
    exe = str(Path(sys.executable).with_name("quad3dof"))
    print("CLI wall time (a fresh process each; `identify` prints the fit's own time):")
    for label, extra in (("15 single-axis runs", ["--match", SINGLE]), ("all open-loop, --horizon 0.5", ["--horizon", "0.5"])):
        cmd = [exe, "identify", "--manifest", str(MANIFEST), "--kind", "open-loop", *extra, "--extras", ",".join(EXTRAS),
               "--out", "/tmp/identify_speed_fit.toml"]
        t0 = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd="/tmp")
        wall = time.perf_counter() - t0
        print(f"  {label}: {wall:.2f} s wall; {out.stdout.splitlines()[0] if out.stdout else out.stderr.strip()}")
    for label, code in (("python + import quad3dof.cli", "import quad3dof.cli"),
                        ("+ build_parser (imports python-control through control.registry)",
                         "import quad3dof.cli as c; c.build_parser()"),
                        ("+ the versions table of the output file (imports rerun)",
                         "import quad3dof.cli as c; c.build_parser(); c._versions()")):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, cwd="/tmp")
        print(f"  {label}: {time.perf_counter() - t0:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="interleaved repeats of each simulate")
    ap.add_argument("--fits", type=int, default=1, help="interleaved repeats of each fit (the best is reported)")
    ap.add_argument("--no-cli", action="store_true")
    ap.add_argument("--no-full", action="store_true")
    args = ap.parse_args()
    g0, values = _start()
    t0 = time.perf_counter()
    single = manifest.read_all(MANIFEST, kind="open-loop", pattern=SINGLE)
    t1 = time.perf_counter()
    every = manifest.read_all(MANIFEST, kind="open-loop")
    t2 = time.perf_counter()
    print(f"reading the logs: {len(single)} single-axis runs {t1 - t0:.2f} s, all {len(every)} open-loop {t2 - t1:.2f} s")
    batches = {"15 single-axis runs": (im.Batch.pack(fit.usable(single)), fit.parameters_for(fit.usable(single), EXTRAS)),
               "all open-loop, 0.5 s pieces": (im.Batch.pack(fit.split(fit.usable(every), 0.5)),
                                               fit.parameters_for(fit.usable(every), EXTRAS))}
    bench_simulate(batches, values, args.repeats)
    bench_fits({"15 single-axis runs": (single, None), "all open-loop runs, --horizon 0.5": (every, 0.5)}, g0, values,
               args.fits)
    if not args.no_full:
        bench_full(every, g0, values)
    if not args.no_cli:
        bench_cli()


if __name__ == "__main__":
    main()
