"""How much the twin's validation depends on where its fit starts.  The fit starts from the
reference's V9 values (`twin_fit.PRIOR`), which reference-fit.md fitted on all 27 windows, the
3-DoF validation windows included.  This fits the split (24 training windows) from single starts
drawn around V9 (log-normal, sd 0.3, seeds 21-25), without holding, and prints each one's training
cost and its 3-DoF validation: whether the minimum the fit keeps is V9's or the training data's.

    python bench/start_sensitivity.py      (about 3 min on 2 idle cores; docs/identification.md quotes it)
"""

from __future__ import annotations

import numpy as np

from quad3dof.identification import scores, twin_fit, workflow

MANIFEST = "../shared/rig-data/manifest.toml"
SEEDS = (21, 22, 23, 24, 25)
SD = 0.3


def main() -> None:
    logs = workflow.read_logs([], MANIFEST, kind="open-loop")
    train, validate, _ = workflow.twin_windows(logs)
    ref = twin_fit.fit(train, validate, starts=1, hold=False, max_nfev=80)  # from V9 itself
    lo = np.array([t.low for t in twin_fit.TERMS])
    hi = np.array([t.high for t in twin_fit.TERMS])
    print("start            training cost   3-DoF validation r / p / y   moving axes")
    runs = [("V9", ref)]
    for seed in SEEDS:
        x0 = twin_fit.PRIOR * np.exp(SD * np.random.default_rng(seed).standard_normal(len(twin_fit.PRIOR)))
        runs.append((f"seed {seed}", twin_fit.fit(train, validate, starts=1, hold=False, max_nfev=80,
                                                  x0=np.clip(x0, lo + 1e-9, hi - 1e-9))))
    for label, r in runs:
        val = scores.family_means(r.validate, r.scores_validate)["3dof"]
        print(f"{label:16s} {r.cost:13.4f}   {' / '.join(f'{v:.1f}' for v in val.values()):27s}  "
              f"{scores.moving_score(r.scores_validate).fit_percent:.1f} %", flush=True)

if __name__ == "__main__":
    main()
