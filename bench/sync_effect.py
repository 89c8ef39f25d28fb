"""What the replay's synchronisation buys: the shipped rig's scores on the 27 open-loop windows
with the gyro bias removed from the rates (as compare and the fit do) and without.

    python bench/sync_effect.py     (about 10 s; docs/identification.md quotes it)
"""

from __future__ import annotations

import dataclasses

from quad3dof.identification import scores, twin_fit, windows, workflow
from quad3dof.twin import calibration, variants


def main() -> None:
    logs = workflow.read_logs([], "../shared/rig-data/manifest.toml", "open-loop")
    rig = calibration.load(variants.IDENTIFIED_PATH)
    ws = [w for w in (windows.select(lg) for lg in logs if lg.omega_rpm is not None) if w is not None]
    raw = [dataclasses.replace(w, log=dataclasses.replace(w.log, rates=w.log.rates + w.log.rate_bias)) for w in ws]

    def families(sel):
        scored = twin_fit.score(sel, twin_fit.simulate(sel, [rig.parameters], rig.timestep_s)[0])
        return scores.family_means(sel, scored)

    synced, unsynced = families(ws), families(raw)
    print("family / axis: NRMSE fit with the bias removed, without, difference [%]")
    for fam, axes in synced.items():
        for axis, v in axes.items():
            u = unsynced[fam][axis]
            print(f"  {fam:10s} {axis:5s} {v:6.1f} {u:6.1f} {v - u:+6.1f}")


if __name__ == "__main__":
    main()
