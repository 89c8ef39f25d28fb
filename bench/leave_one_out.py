"""Leave-one-run-out prediction of the multi-axis runs: for each roll-pitch and 3-DoF window (13),
the twin is fitted on the other 26 windows (the default fit: 3 starts, unpinnable terms held) and
replays the one left out.  Scored by the moving-axes rule (`identification.scores`), per family
and over all 13; with --reference, the reference's model class (bench/reference_class.py) is
refitted the same way, one start from V9 (about 2 min per window).

A wider held-out estimate than the 3-DoF split alone: 13 runs, each predicted by a fit that did not
see it.  Every fit starts from the V9 values, which saw all 27 windows (bench/start_sensitivity.py
shows perturbed starts reach the same minimum).

    python bench/leave_one_out.py [--reference]      (about 7 min on 2 idle cores; 25 min in all with
                                                      --reference; docs/identification.md quotes it)
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import least_squares

from quad3dof.identification import scores, twin_fit, workflow

import reference_class as rc

MANIFEST = "../shared/rig-data/manifest.toml"
FAMILIES = ("roll-pitch", "3dof")


def _reference_fit(train) -> np.ndarray:
    model = rc.ReferenceClass(train)
    sol = least_squares(model.residuals, np.clip(rc.V9, rc.LOW + 1e-12, rc.HIGH - 1e-12), bounds=(rc.LOW, rc.HIGH),
                        x_scale=rc.SCALE, method="trf", max_nfev=100, diff_step=1e-3)
    return sol.x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", action="store_true", help="also refit the reference's model class")
    args = ap.parse_args()
    logs = workflow.read_logs([], MANIFEST, kind="open-loop")
    ws, _, _ = workflow.twin_windows(logs, validate_pattern=None)
    held = [i for i, w in enumerate(ws) if w.family in FAMILIES]
    out: dict[str, list] = {"twin": [], "reference class": []}
    t0 = time.perf_counter()
    for i in held:
        train = [w for k, w in enumerate(ws) if k != i]
        r = twin_fit.fit(train, [ws[i]])
        out["twin"].append((ws[i], r.scores_validate[0]))
        line = f"{ws[i].log.source.split('OpenLoop/')[-1]:28s} twin " + ", ".join(
            f"{a} {v:.1f}" for a, v in r.scores_validate[0].fit_percent.items())
        if args.reference:
            x = _reference_fit(train)
            s = twin_fit.score([ws[i]], rc.ReferenceClass([ws[i]]).replay(x))[0]
            out["reference class"].append((ws[i], s))
            line += " | reference class " + ", ".join(f"{a} {v:.1f}" for a, v in s.fit_percent.items())
        print(line, flush=True)
    print(f"{len(held)} windows in {time.perf_counter() - t0:.0f} s")
    for name, pairs in out.items():
        if not pairs:
            continue
        for fam in FAMILIES:
            sel = [s for w, s in pairs if w.family == fam]
            print(f"{name}, {fam} ({len(sel)} runs): {scores.moving_score(sel).text()}")
        print(f"{name}, all {len(pairs)}: {scores.moving_score([s for _, s in pairs]).text()}")


if __name__ == "__main__":
    main()
