"""Parameter recovery over random rigs: the default identification, from generic priors, on the
logs of rigs drawn by the tests' synthetic-rig simulator (tests/synthrig.py: its own rigid-body
physics, thrust curve, lag, friction, noise and bias; it imports nothing of quad3dof), scored on
each rig's held-out 3-DoF runs.

For each rig (seeds from --first-seed on; a draw the simulator cannot keep off the stops is skipped
and says so): synthrig.draw(S), its six training runs and two held-out runs written as
CSV and a manifest, `workflow.identify` with the default options (what `quad3dof identify
--manifest train.toml` runs), the held-out runs replayed whole from their first row.  Per rig:

- the worst NRMSE fit over the held-out axes that move >= 10 deg, the worst RMSE over the others;
- pass: that fit >= 90 % and that RMSE <= 0.5 deg (the target);
- the ceiling: the same worst fit of the twin with the rig's true terms (`synthrig.twin_terms`),
  replayed from the same measured starts (an unstable rig's replay grows its start's error);
- the informed terms (not held by the prior) whose printed 95 % interval holds the truth, or
  whose value is within 10 % of it;
- the held-out axes' 90 % band coverage (`compare.ensemble_bands`: twins drawn from the fit's
  posterior), whose target is 0.80-0.97.

Prints a line per rig and the distribution; --out writes the rows as TOML.

    python bench/recovery.py [--rigs 20] [--first-seed 0] [--out recovery.toml]
        (about 80 s a rig on 2 cores, 25 s of it the identification; docs/identification.md quotes it)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from quad3dof.identification import compare, fit, terms as T, windows, workflow
from quad3dof.identification import logs as logs_lib
from quad3dof.core import tomlfile
from quad3dof.twin import calibration, model
from quad3dof.twin.calibration import RigParameters

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import synthrig  # noqa: E402  (the tests' simulator)

#: the twin's rings (pitch ring Iyy, pitch ring Izz, yaw ring Izz) [kg m^2] (models/quad3dof.xml)
RINGS = (3e-4, 2e-4, 4e-4)
#: the twin's arm, pivot to rotor [m] (models/quad3dof.xml)
ARM_M = 0.2
FIT_TARGET_PCT = 90.0
RMSE_TARGET_DEG = 0.5


def _rig(seed: int, folder: Path) -> dict | None:
    """The rig of a seed identified and scored, or None when the simulator finds no runs of it that
    stay off the stops (an unstable draw: a CG far above the pivot)."""
    truth = synthrig.draw(seed)
    try:
        manifest, held = synthrig.write(folder, truth, synthrig.runs(truth, seed))
    except RuntimeError as exc:
        print(f"rig {seed:2d}: skipped ({exc})", flush=True)
        return None
    train, _, _ = workflow.split(workflow.read_logs([], str(manifest)), None)
    val = [w for w in (windows.select(logs_lib.read_csv(p)) for p in held) if w is not None]
    t0 = time.perf_counter()
    res = fit.identify(train, val)
    elapsed = time.perf_counter() - t0
    moving, small = [], []
    for s in res.scores_validate:
        for a, f in s.fit_percent.items():
            (moving if s.travel_deg[a] >= 10.0 else small).append((f, s.rmse_deg[a]))
    base = RigParameters.of_spec(model.build_spec("handbook")[0])
    tt = synthrig.twin_terms(truth, base.inertia_kgm2[1], ARM_M, calibration.FRAME_MASS_KG, RINGS)
    informed = [e for e in res.estimates if not e.held_by_prior]
    covered = [e for e in informed if e.low <= tt[e.name] <= e.high or abs(e.value - tt[e.name]) <= 0.1 * abs(tt[e.name])]
    cover = [v for c in compare.ensemble_bands(val, res.parameters, res.timestep_s, res.posterior)[1]
             for v in c.values()] if res.posterior is not None else []
    worst_fit = min((f for f, _ in moving), default=float("nan"))
    worst_rmse = max((r for _, r in small), default=0.0)
    # the ceiling: the twin with the true terms, replayed from the same measured starts
    p_true = T.from_vector([tt[n] for n in T.NAMES], res.parameters)
    truth_fit = min((f for s in fit.score(val, p_true, res.timestep_s) for a, f in s.fit_percent.items()
                     if s.travel_deg[a] >= 10.0), default=float("nan"))
    return {"seed": seed, "esc": truth.esc, "thrust_exponent": truth.exponent, "motor_tau_s": truth.tau_s,
            "rate_hz": truth.rate_hz, "worst_moving_fit_percent": worst_fit, "worst_small_rmse_deg": worst_rmse,
            "truth_worst_moving_fit_percent": truth_fit,
            "passes": bool(worst_fit >= FIT_TARGET_PCT and worst_rmse <= RMSE_TARGET_DEG),
            "fit_percent": [[float(v) for v in s.fit_percent.values()] for s in res.scores_validate],
            "terms_informed": len(informed), "terms_covered": len(covered),
            "exponent_found": res.parameters.thrust_exponent, "tau_found_s": res.parameters.motor_tau_s,
            "band_coverage_90": [float(v) for v in cover],
            "elapsed_s": elapsed}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", type=int, default=20, help="how many rigs")
    ap.add_argument("--first-seed", type=int, default=0, help="the seed of the first rig drawn")
    ap.add_argument("--out", help="write the rows as TOML")
    args = ap.parse_args()
    rows: list[dict] = []
    seed = args.first_seed
    with tempfile.TemporaryDirectory() as tmp:
        while len(rows) < args.rigs:
            r = _rig(seed, Path(tmp) / f"rig{seed}")
            seed += 1
            if r is None:
                continue
            rows.append(r)
            print(f"rig {r['seed']:2d} ({r['esc']:9s} n {r['thrust_exponent']:.2f}, tau {1e3 * r['motor_tau_s']:4.1f} ms, "
                  f"{r['rate_hz']:.0f} Hz): worst moving axis {r['worst_moving_fit_percent']:5.1f} % (the truth's "
                  f"{r['truth_worst_moving_fit_percent']:5.1f} %), worst small "
                  f"axis {r['worst_small_rmse_deg']:.2f} deg, terms {r['terms_covered']}/{r['terms_informed']}, "
                  f"n found {r['exponent_found']:.2f}, tau found {1e3 * r['tau_found_s']:.1f} ms, band coverage "
                  f"{np.mean(r['band_coverage_90']) if r['band_coverage_90'] else float('nan'):.2f}, "
                  f"{r['elapsed_s']:.0f} s {'pass' if r['passes'] else 'FAIL'}", flush=True)
    worst = np.array([r["worst_moving_fit_percent"] for r in rows])
    q = np.percentile(worst, [0, 10, 25, 50, 75, 100])
    print(f"{len(rows)} rigs: worst moving-axis fit min {q[0]:.1f}, p10 {q[1]:.1f}, p25 {q[2]:.1f}, median {q[3]:.1f}, "
          f"p75 {q[4]:.1f}, max {q[5]:.1f} %; pass {sum(r['passes'] for r in rows)}/{len(rows)}; "
          f"terms within their intervals {sum(r['terms_covered'] for r in rows)}/"
          f"{sum(r['terms_informed'] for r in rows)}; {np.mean([r['elapsed_s'] for r in rows]):.0f} s a rig")
    ceiling = np.array([r["truth_worst_moving_fit_percent"] for r in rows])
    print(f"the true terms from the same measured starts: worst moving-axis fit min {ceiling.min():.1f}, median "
          f"{np.median(ceiling):.1f} %; rigs at 90 % or more: {int(np.sum(ceiling >= FIT_TARGET_PCT))}/{len(rows)}")
    cover = np.array([v for r in rows for v in r["band_coverage_90"]])
    if cover.size:
        print(f"90 % bands on the held-out axes: mean coverage {cover.mean():.2f}, rigs with mean in [0.80, 0.97]: "
              f"{sum(0.80 <= np.mean(r['band_coverage_90']) <= 0.97 for r in rows if r['band_coverage_90'])}/{len(rows)}")
    if args.out:
        Path(args.out).write_text(tomlfile.dumps({"rig": rows}))


if __name__ == "__main__":
    main()
