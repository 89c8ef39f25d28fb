"""The reference fit's model class (shared/rig-data/reference-fit.md, "Model class"), written
here a second time in numpy, refitted with its protocol on the split the twin's validation uses
(train on the 24 other windows, score the shared 3-DoF runs I-III), next to the twin itself.

The reference class: ZYX Euler angles as gimbal angles, `(E^T J E) q'' = E^T (tau - w x J w -
J E' q') + Q` on the free coordinates with J at Table 1's diagonal; roll / pitch torques
k1 (F2 - F4), k2 (F1 - F3), yaw k3 (F1 + F3) - k3b (F2 + F4) with F_i = e_i 300^2 (W_i / 300)^n
on the commanded speed [rad/s], e = (1, 1, rho13, rho24); the rotor gyroscopic term
Ir Or (q, -p, 0); gravity G x g_b plus Gpr sin(theta) on pitch; friction -Fc tanh(q' / 0.01) -
Bv q'; RK4 with 4 sub-steps per row (the spin-up reaction Ir dOr/dt is zero: the open-loop
commands are constant and V9 has no motor lag).  17 terms (V9), scipy's trf from three starts (the
published V9 values, then two log-normal perturbations, sd 0.3, seed 0; V9 was fitted on all 27
windows, the 3 validation windows included, and the twin's fit starts from it too), the same windows,
start states and weights as the twin's fit.

It answers whether the twin's validation trails the reference's published 3-DoF scores because
of its model class (MuJoCo against these equations) or not: both are scored by the same code.

    python bench/reference_class.py      (about 3 min on 2 idle cores; docs/identification.md quotes it)
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import least_squares

from quad3dof.identification import scores, twin_fit, windows, workflow
from quad3dof.identification.fit import LogScore
from quad3dof.twin import model as twin_model

MANIFEST = "../shared/rig-data/manifest.toml"
#: Table 1 [kg m^2]: Ixx, Iyy, Izz and the rotor's inertia
J = np.array([0.02839, 0.03066, 0.0439])
I_ROTOR = 4.4398e-5
RAD_S_PER_RPM = 2 * np.pi / 60
NAMES = ("k1", "k2", "k3", "k3b", "Gx", "Gy", "Gz", "Gpr", "Fc_roll", "Fc_pitch", "Fc_yaw",
         "Bv_roll", "Bv_pitch", "Bv_yaw", "n", "rho13", "rho24")
#: reference-fit.md's V9 values on all 27 windows (the start point)
V9 = np.array([1.32e-6, 1.42e-6, 3.1e-7, 2.8e-7, 0.055, 0.024, -0.108, 0.041, 0.026, 0.0, 0.019,
               0.061, 0.052, 0.205, 2.77, 1.35, 1.35])
SCALE = np.array([1e-6, 1e-6, 3e-7, 3e-7, 0.05, 0.05, 0.05, 0.05, 0.01, 0.01, 0.01, 0.03, 0.03, 0.1, 0.5, 0.3,
                  0.3])
LOW = np.array([1e-8, 1e-8, 1e-9, 1e-9, -0.5, -0.5, -0.5, -0.5, 0, 0, 0, 0, 0, 0, 1.0, 0.3, 0.3])
HIGH = np.array([1e-4, 1e-4, 1e-4, 1e-4, 0.5, 0.5, 0.5, 0.5, 0.3, 0.3, 0.3, 1, 1, 2, 4.0, 3, 3])
SUBSTEPS = 4


class ReferenceClass:
    """The reference equations over a batch of windows (each with its own free axes)."""

    def __init__(self, ws: list[windows.Window]) -> None:
        self.ws = ws
        self.free = np.array([w.free_mask for w in ws])
        self.x0 = np.array([np.concatenate([w.attitude0, w.euler_rates0]) for w in ws])
        self.omega = np.array([w.log.omega_rpm[w.start] * RAD_S_PER_RPM for w in ws])
        self.rows = max(w.rows for w in ws)
        self.dt = ws[0].log.sample_time_s / SUBSTEPS

    def _deriv(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        k1, k2, k3, k3b, gx, gy, gz, gpr, fr, fp, fy, br, bp, by, n, r13, r24 = p
        q, qd = x[:, :3], x[:, 3:]
        ph, th = q[:, 0], q[:, 1]
        phd, thd = qd[:, 0], qd[:, 1]
        s, c = np.sin, np.cos
        e = np.zeros((len(x), 3, 3))
        e[:, 0, 0], e[:, 0, 2] = 1, -s(th)
        e[:, 1, 1], e[:, 1, 2] = c(ph), s(ph) * c(th)
        e[:, 2, 1], e[:, 2, 2] = -s(ph), c(ph) * c(th)
        ed = np.zeros_like(e)
        ed[:, 0, 2] = -c(th) * thd
        ed[:, 1, 1], ed[:, 1, 2] = -s(ph) * phd, c(ph) * c(th) * phd - s(ph) * s(th) * thd
        ed[:, 2, 1], ed[:, 2, 2] = -c(ph) * phd, -s(ph) * c(th) * phd - c(ph) * s(th) * thd
        w = np.einsum("nij,nj->ni", e, qd)
        f = np.array([1, 1, r13, r24]) * 300**2 * (self.omega / 300) ** n
        tau = np.column_stack([k1 * (f[:, 1] - f[:, 3]), k2 * (f[:, 0] - f[:, 2]),
                               k3 * (f[:, 0] + f[:, 2]) - k3b * (f[:, 1] + f[:, 3])])
        o_r = self.omega[:, 0] - self.omega[:, 1] + self.omega[:, 2] - self.omega[:, 3]
        tau += I_ROTOR * o_r[:, None] * np.column_stack([w[:, 1], -w[:, 0], np.zeros(len(x))])
        tau += np.cross(np.array([gx, gy, gz]), np.column_stack([-s(th), s(ph) * c(th), c(ph) * c(th)]))
        rhs = np.einsum("nji,nj->ni", e, tau - np.cross(w, J * w) - J * np.einsum("nij,nj->ni", ed, qd))
        rhs[:, 1] += gpr * s(th)
        rhs -= np.array([fr, fp, fy]) * np.tanh(qd / 0.01) + np.array([br, bp, by]) * qd
        m = np.einsum("nki,k,nkj->nij", e, J, e)
        free = self.free
        m = np.where(free[:, :, None] & free[:, None, :], m, 0) + np.eye(3) * (~free)[:, :, None]
        qdd = np.linalg.solve(m, np.where(free, rhs, 0)[..., None])[..., 0]
        return np.concatenate([np.where(free, qd, 0), qdd], axis=1)

    def replay(self, p: np.ndarray) -> list[np.ndarray]:
        """The angles (rows, 3) [rad] of each window."""
        x, dt = self.x0.copy(), self.dt
        out = [x[:, :3].copy()]
        for _ in range(self.rows - 1):
            for _ in range(SUBSTEPS):
                a = self._deriv(x, p)
                b = self._deriv(x + dt / 2 * a, p)
                c = self._deriv(x + dt / 2 * b, p)
                d = self._deriv(x + dt * c, p)
                x = np.clip(np.nan_to_num(x + dt / 6 * (a + 2 * b + 2 * c + d)), -20.0, 20.0)
            out.append(x[:, :3].copy())
        traj = np.array(out)
        return [traj[:w.rows, i] for i, w in enumerate(self.ws)]

    def residuals(self, p: np.ndarray) -> np.ndarray:
        parts = []
        for w, q in zip(self.ws, self.replay(p)):
            y, wt = w.log.attitude[w.start:w.stop], w.weights()
            parts += [wt[j] * (q[:, j] - y[:, j]) for j in range(3) if wt[j] > 0]
        return np.concatenate(parts)


def _report(label: str, train, s_train: list[LogScore], validate, s_validate: list[LogScore]) -> None:
    fam = scores.family_means(train, s_train)
    print(f"{label}: training " + "; ".join(f"{f} " + " / ".join(f"{v:.1f}" for v in a.values())
                                          for f, a in fam.items()))
    val = scores.family_means(validate, s_validate)["3dof"]
    print(f"{label}: validation 3-DoF r / p / y " + " / ".join(f"{v:.1f}" for v in val.values())
          + f" (mean {np.mean(list(val.values())):.1f}); {scores.moving_score(s_validate).text()}")


def main() -> None:
    logs = workflow.read_logs([], MANIFEST, kind="open-loop")
    t0 = time.perf_counter()
    twin, _ = workflow.identify_twin(logs)
    t_twin = time.perf_counter() - t0
    _report(f"twin (MuJoCo, {t_twin:.0f} s)", twin.train, list(twin.scores_train), twin.validate,
            list(twin.scores_validate))
    train, validate = list(twin.train), list(twin.validate)
    model = ReferenceClass(train)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    best = None
    for k in range(3):
        z = V9 if k == 0 else V9 * np.exp(0.3 * rng.standard_normal(len(V9)))
        sol = least_squares(model.residuals, np.clip(z, LOW + 1e-12, HIGH - 1e-12), bounds=(LOW, HIGH),
                            x_scale=SCALE, method="trf", max_nfev=100, diff_step=1e-3)
        print(f"  reference class, start {k}: cost {sol.cost:.4f} after {sol.nfev} evaluations")
        best = sol if best is None or sol.cost < best.cost else best
    assert best is not None
    print("  " + ", ".join(f"{n} {v:.3g}" for n, v in zip(NAMES, best.x)))
    s_train = list(twin_fit.score(train, model.replay(best.x)))
    s_validate = list(twin_fit.score(validate, ReferenceClass(validate).replay(best.x)))
    _report(f"reference class (numpy, {time.perf_counter() - t0:.0f} s)", train, s_train, validate, s_validate)
    numpy_v9 = ReferenceClass(validate).replay(V9)
    _report("the reference class at the published V9 values (fitted on all 27, the 3-DoF runs included)", train,
            list(twin_fit.score(train, model.replay(V9))), validate, list(twin_fit.score(validate, numpy_v9)))
    base = twin_fit.RigParameters.of_spec(twin_model.build_spec("handbook", visuals=False)[0])
    mujoco_v9 = twin_fit.simulate(validate, [twin_fit.from_vector(twin_fit.PRIOR, base)])[0]
    _report("the twin at the V9 values (twin_fit.PRIOR)", train,
            list(twin_fit.score(train, twin_fit.simulate(train, [twin_fit.from_vector(twin_fit.PRIOR, base)])[0])),
            validate, list(twin_fit.score(validate, mujoco_v9)))
    gap = max(float(np.degrees(np.nanmax(np.abs(a - b)))) for a, b in zip(mujoco_v9, numpy_v9))
    print(f"the twin and the numpy model at V9 on the validation windows: largest angle difference {gap:.2f} deg")
    print("reference-fit.md's V9 row (fitted on the 24): training pitch 71.8; roll 77.9; yaw 73.7; "
          "roll-pitch 63.3 / 52.8; validation 72.1 / 66.8 / 30.6 (mean 56.5), chosen among 11 variants on "
          "these 3 windows; by the moving-axes rule (roll and pitch move >= 10 deg in all 3, yaw in none) "
          f"{(3 * 72.1 + 3 * 66.8) / 6:.1f} % over 6")


if __name__ == "__main__":
    main()
