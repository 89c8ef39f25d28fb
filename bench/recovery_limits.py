"""What limits parameter recovery on synthetic rigs: per rig (tests/synthrig.py, seeds as in
bench/recovery.py), the held-out 3-DoF runs' worst NRMSE fit [%]

- truth: the true terms mapped onto the twin (`synthrig.twin_terms`), replayed by MuJoCo from the
  logged start (the ceiling of the twin's model class on these logs), from a noise-free log of
  the same runs (the same motion, exact start state), and at the MJCF's 1 ms step;
- fit: the default identification (`fit.identify`), from the logged start and from the exact one;
- local: a local solve of the fit's own problem started at the truth, with its training cost
  against the fit's (a lower cost there means the fit stopped in another minimum).

    python bench/recovery_limits.py [--seeds 0,6,7]     (about 1 min a rig on 2 cores;
                                                         docs/identification.md quotes it)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

from quad3dof.identification import fit, terms as T, windows, workflow
from quad3dof.identification import logs as logs_lib
from quad3dof.twin import calibration, model
from quad3dof.twin.calibration import RigParameters

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import synthrig  # noqa: E402  (the tests' simulator)

#: the twin's rings (pitch ring Iyy, pitch ring Izz, yaw ring Izz) [kg m^2] (models/quad3dof.xml)
RINGS = (3e-4, 2e-4, 4e-4)
#: the twin's arm, pivot to rotor [m] (models/quad3dof.xml)
ARM_M = 0.2
#: the MJCF's own physics step [s] (models/quad3dof.xml), against the fit's 5 ms
ONE_MS = 0.001


def _worst(ws, p: RigParameters) -> float:
    return min(v for s in fit.score(ws, p, fit.TIMESTEP_S) for v in s.fit_percent.values())


def _held(folder: Path, truth: synthrig.Truth, seed: int) -> tuple[Path, list]:
    manifest, held = synthrig.write(folder, truth, synthrig.runs(truth, seed))
    return manifest, [w for w in (windows.select(logs_lib.read_csv(p)) for p in held) if w is not None]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,6,7", help="comma list of synthrig seeds")
    args = ap.parse_args()
    base = RigParameters.of_spec(model.build_spec("handbook")[0])
    prior = T.Prior.handbook(base)
    for seed in (int(s) for s in args.seeds.split(",")):
        truth = synthrig.draw(seed)
        clean = dataclasses.replace(truth, noise_angle_deg=0.0, noise_rate_dps=0.0, bias_dps=(0.0, 0.0, 0.0))
        tt = synthrig.twin_terms(truth, base.inertia_kgm2[1], ARM_M, calibration.FRAME_MASS_KG, RINGS)
        xt = np.asarray(T.physical(np.array([tt[n] for n in T.NAMES]), prior))
        p_true = T.from_vector(xt, base)
        with tempfile.TemporaryDirectory() as tmp:
            try:
                manifest, val = _held(Path(tmp) / "logged", truth, seed)
                _, val_exact = _held(Path(tmp) / "exact", clean, seed)
            except RuntimeError as exc:
                print(f"rig {seed:2d}: skipped ({exc})", flush=True)
                continue
            train = workflow.split(workflow.read_logs([], str(manifest)), None)[0]
            res = fit.identify(train, val)
            problem = fit.Problem.of(train, prior, fit.DEFAULTS)
            z_fit = T.to_z(T.to_vector(res.parameters))
            problem = problem.scaled(problem.error_scale(z_fit))
            local = problem.solve(T.to_z(xt), fit.DEFAULTS.max_nfev, [0])
            p_local = T.from_vector(T.from_z(local.x), base)
            at_1ms = min(v for sc in fit.score(val, p_true, ONE_MS) for v in sc.fit_percent.values())
            print(f"rig {seed:2d}: truth {_worst(val, p_true):5.1f} (exact start {_worst(val_exact, p_true):5.1f}, "
                  f"1 ms {at_1ms:5.1f}); "
                  f"fit {_worst(val, res.parameters):5.1f} (exact start {_worst(val_exact, res.parameters):5.1f}), "
                  f"cost {problem.cost(z_fit):.2f}; local from the truth {_worst(val, p_local):5.1f}, "
                  f"cost {float(local.cost):.2f}", flush=True)


if __name__ == "__main__":
    main()
