"""Leave-one-run-out prediction of the shared rig's multi-axis runs: for each roll-pitch and 3-DoF
window (13 of the 27 open-loop windows), the default identification (generic priors, no start
handed to it) is fitted on the other 26 windows and replays the one left out whole.  Scored by
the moving-axes rule of reference-fit.md (`identification.scores`), per family and over all 13.

A wider held-out estimate than the 3-DoF split alone: 13 runs, each predicted by a fit that did
not see it.  Each is scored twice: whole (this project's rule, `identification.windows`) and over
its first 1 s (the reference's windows truncated to 1 s, reference-fit.md's protocol; the
windows shorter than that are the same).

    python bench/leave_one_out.py [--families roll-pitch,3dof]    (about 13 min on 2 idle cores;
                                                                   docs/identification.md quotes it)
"""

from __future__ import annotations

import argparse
from pathlib import Path
import dataclasses
import time

import numpy as np

from quad3dof.core import paths
from quad3dof.identification import fit, scores, workflow

MANIFEST = str(paths.shared_manifest(Path(__file__).resolve().parent.parent))  # $QUAD3DOF_SHARED, else ../shared beside the checkout
#: the reference's truncated windows [s]
TRUNCATE_S = 1.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", default="roll-pitch,3dof", help="the families left out one run at a time")
    args = ap.parse_args()
    families = tuple(args.families.split(","))
    ws, _, _ = workflow.split(workflow.read_logs([], MANIFEST, kind="open-loop"), None)
    held = [i for i, w in enumerate(ws) if w.family in families]
    out, short = [], []
    t0 = time.perf_counter()
    for i in held:
        w = ws[i]
        res = fit.identify([v for k, v in enumerate(ws) if k != i], [w])
        s = res.scores_validate[0]
        cut = dataclasses.replace(w, stop=min(w.stop, w.start + int(round(TRUNCATE_S / w.log.sample_time_s)) + 1))
        s1 = fit.score([cut], res.parameters, fit.TIMESTEP_S)[0]
        out.append((w, s))
        short.append((w, s1))
        print(f"{w.log.source.split('OpenLoop/')[-1]:28s} whole: " + ", ".join(
            f"{a} {v:.1f} % ({s.travel_deg[a]:.0f} deg)" for a, v in s.fit_percent.items())
            + "; first 1 s: " + ", ".join(f"{a} {v:.1f} % ({s1.travel_deg[a]:.0f} deg)" for a, v in s1.fit_percent.items())
            + f"  [{res.elapsed_s:.0f} s]", flush=True)
    print(f"{len(held)} windows in {time.perf_counter() - t0:.0f} s")
    for title, rows in (("whole windows", out), ("first 1 s", short)):
        for fam in families:
            sel = [s for w, s in rows if w.family == fam]
            print(f"{title}, {fam}: {scores.moving_score(sel).text()}")
        print(f"{title}, all {len(rows)}: {scores.moving_score([s for _, s in rows]).text()}")
        moving = [v for _, s in rows for a, v in s.fit_percent.items() if s.travel_deg[a] >= scores.MOVING_DEG]
        print(f"{title}, moving axes: median {np.median(moving):.1f} %, min {min(moving):.1f} %")


if __name__ == "__main__":
    main()
