"""The paper's Gamma (Table 9's quantities) as the twin's reduced model: computed from an
identified twin, and fitted by the paper's method, NLS-TRR, as an alternative identification.

`of_rig` is the Gamma of a rig (its MuJoCo inertia about the pivot, `twin.linear.rig_gamma`):
what an identified rig file carries in its `[gamma]` table and `gains --gammas FILE` designs on.

`identify` is the paper's identification: trust-region least squares on the reduced model
(`identification.reduced`: eq. 1-4 with the input gains at Table 1's b, d, d_cg, plus pendulum,
viscous, Coulomb and motor-lag extras), over the same windows and segments, with the same
weights, as the twin's fit (`identification.fit`), from the same generic start: the regression
stage's twin (`identification.regression`) turned into this model's terms.  G4 is fitted as
rho sqrt(G3 G11) with |rho| < 1, so G4^2 < G3 G11 always (the roll-yaw inverse inertia stays
positive definite).  The result is the same `Identification`, its parameters the twin that has
this reduced model's inertia, input gains, pendulum and friction at the anchored pitch inertia
(`to_rig`), so its file is read by compare, run and gains alike.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares

from quad3dof.identification import fit, reduced, terms as T, windows as W
from quad3dof.identification.scores import LogScore
from quad3dof.identification.windows import Window
from quad3dof.twin import calibration, kinematics, linear, model
from quad3dof.twin.calibration import RigParameters
from quad3dof.core.errors import InputError
from quad3dof.twin.gamma import GAMMA_NAMES, Gamma

GRAVITY = 9.81  # [m/s^2]
#: the fitted vector: the Gamma with G4 as rho, then the extras
NAMES = ("G1", "G2", "G3", "rho", "G5", "G6", "G7", "G8", "G9", "G10", "G11", "k_roll", "k_pitch", "o_roll",
         "o_pitch", "c_roll", "c_pitch", "c_yaw", "f_roll", "f_pitch", "f_yaw", "tau_motor")
#: held at the start's values: the couplings and gyroscopic ratios of the inertia, which short runs hardly
#: excite (fitted freely they run to their bounds)
HELD = ("G1", "G2", "G5", "G6", "G7", "G9", "G10")
FREE = tuple(n for n in NAMES if n not in HELD)
RHO_MAX = 0.99


def of_rig(p: RigParameters | calibration.Calibration) -> Gamma:
    """The Gamma of a rig (all axes free; its inertia about the pivot with the rings' share at zero
    attitude)."""
    return linear.rig_gamma(model.build("handbook", parameters=p))


def _bounds(name: str, x0: float) -> tuple[float, float]:
    if name == "rho":
        return -RHO_MAX, RHO_MAX
    if name in ("G3", "G8", "G11"):
        return x0 / 30.0, x0 * 30.0
    if name.startswith(("c_", "f_")) or name == "tau_motor":
        return 0.0, max(5.0 * abs(x0), 50.0 if name.startswith(("c_", "f_")) else 0.4)
    return -max(5.0 * abs(x0), 5.0), max(5.0 * abs(x0), 5.0)


def _values(v: np.ndarray) -> dict[str, float]:
    """Reduced-model values from the fitted vector (G4 from rho)."""
    d = dict(zip(NAMES, (float(a) for a in v)))
    d["G4"] = d.pop("rho") * math.sqrt(d["G3"] * d["G11"])
    return d


def start_from(p: RigParameters, gamma: Gamma) -> np.ndarray:
    """A twin's terms as the reduced model's, with Table 1's b and d: its Gamma with the input rows
    scaled by its thrust and drag over b and d at hover, and its gravity, friction and damping in
    acceleration units."""
    b_eff = float(np.mean(p.thrust_gain)) / _w0() ** 2
    d_eff = b_eff * float(np.mean(p.yaw_drag_arm_m))
    g = gamma.as_dict()
    c = reduced.mjcf_constants()
    sb, sd = b_eff / c.b, d_eff / c.d
    g.update(G3=g["G3"] * sb, G8=g["G8"] * sb, G11=g["G11"] * sd, G4=g["G4"] * math.sqrt(sb * sd))
    ixx, iyy, izz, _ = p.inertia_kgm2
    m_g = calibration.FRAME_MASS_KG * GRAVITY
    ring_g = RING_MASS_KG * GRAVITY
    # gravity (twin.linear.gravity_moments): roll m g (c_y cos phi - c_z sin phi) cos theta, pitch
    # -m g (c_z sin theta + c_x cos phi cos theta), plus the pitch ring's -m_r g z_r sin theta
    extras = {"k_roll": -m_g * p.cg_m[2] / ixx, "k_pitch": -(m_g * p.cg_m[2] + ring_g * p.pitch_ring_cg_z_m) / iyy,
              "o_roll": m_g * p.cg_m[1] / ixx, "o_pitch": -m_g * p.cg_m[0] / iyy,
              # the body dampers act about the hinges at a level attitude (E = I)
              **{f"c_{a}": (p.damping_nms[i] + p.body_damping_nms[i]) / j
                 for i, (a, j) in enumerate(zip(("roll", "pitch", "yaw"), (ixx, iyy, izz)))},
              **{f"f_{a}": p.friction_nm[i] / j for i, (a, j) in enumerate(zip(("roll", "pitch", "yaw"),
                                                                                 (ixx, iyy, izz)))},
              "tau_motor": p.motor_tau_s}
    rho = g["G4"] / math.sqrt(g["G3"] * g["G11"])
    vals = {**g, **extras, "rho": float(np.clip(rho, -RHO_MAX * 0.99, RHO_MAX * 0.99))}
    return np.array([vals[n] for n in NAMES], dtype=float)


#: the MJCF's pitch ring mass [kg]: `to_rig` puts the pitch-only pendulum there
RING_MASS_KG = T.PITCH_RING_MASS_KG
#: how far inside the triangle inequality of the principal inertias `to_rig` keeps Izz [-]
RIGID_MARGIN = 0.9


def _w0() -> float:
    """The MJCF's reference speed of the rotor curves, W0 [rad/s]."""
    spec = model.load_spec()  # (held: the numeric's data lives in the spec)
    return float(spec.numeric("thrust_ref_speed_rad_s").data[0])


def to_rig(values: dict[str, float], base: RigParameters) -> RigParameters:
    """The twin that has the reduced model's dynamics at the anchored pitch inertia: its inertia
    the inverse of the Gamma's input rows times s = Iyy(anchor) G8 (b fixed: the rows are torque
    gains over inertia), every rotor's thrust at W0 s b W0^2 and drag arm d / b (exponents 2), the
    CG from the roll pendulum and the offsets, the pitch ring's height from the rest of pitch's, friction and
    damping from their acceleration units; clipped to a physical rig (`terms.physical`).

    The reduced model holds Table 1's d, so its yaw row can ask for a yaw inertia no rigid body has
    beside the others (Izz > Ixx + Iyy: on the shared rig, whose drag arm is a third of d / b).  The
    twin's drag arm is its own term, so it takes that factor kappa: Izz is the nearest rigid value
    (`RIGID_MARGIN` inside the triangle inequality) and the drag arm kappa d / b, which keeps the yaw
    acceleration per drag torque, yaw friction and damping; the roll-yaw product keeps roll's
    response to yaw torque."""
    c = reduced.mjcf_constants()
    j_ry = np.linalg.inv(np.array([[values["G3"], values["G4"]], [values["G4"], values["G11"]]]))
    iyy_eff = 1.0 / values["G8"]
    s = base.inertia_kgm2[1] / iyy_eff
    # the tensor's roll-yaw entry is -Ixz (`twin.calibration`)
    ixx, izz, ixz = s * j_ry[0, 0], s * j_ry[1, 1], -s * j_ry[0, 1]
    iyy = base.inertia_kgm2[1]
    izz_rigid = float(np.clip(izz, abs(ixx - iyy) / RIGID_MARGIN, (ixx + iyy) * RIGID_MARGIN))
    kappa, izz = izz_rigid / izz, izz_rigid
    m_g = calibration.FRAME_MASS_KG * GRAVITY
    cg_z = -values["k_roll"] * ixx / m_g
    cg_x, cg_y = -values["o_pitch"] * iyy / m_g, values["o_roll"] * ixx / m_g
    ring_z = -(values["k_pitch"] * iyy + m_g * cg_z) / (RING_MASS_KG * GRAVITY)
    ir = max(0.5 * (abs(values["G5"]) * ixx + abs(values["G9"]) * iyy), 1e-6)
    x = np.array([ixx, izz, ixz, ir, *([s * c.b * _w0() ** 2] * 4), 2.0, kappa * c.d / c.b, kappa * c.d / c.b, 2.0,
                  cg_x, cg_y, cg_z, ring_z, values["f_roll"] * ixx, values["f_pitch"] * iyy, values["f_yaw"] * izz,
                  values["c_roll"] * ixx, values["c_pitch"] * iyy, values["c_yaw"] * izz,
                  0.0, 0.0, 0.0,  # the reduced model's damping is the hinges' (its c per axis)
                  values["tau_motor"]])
    prior = T.Prior.handbook(base)
    return T.from_vector(T.physical(x, prior), base)


@dataclasses.dataclass(frozen=True)
class _Problem:
    """The reduced model's least squares over the segments (the twin fit's weights)."""

    segments: tuple[Window, ...]
    weights: tuple[np.ndarray, ...]
    batch: reduced.Batch

    @classmethod
    def of(cls, train: Sequence[Window], horizon_s: float | None) -> _Problem:
        segs, wts = [], []
        for w in train:
            wt = fit.weights(w)
            for sg in W.segments(w, horizon_s):
                segs.append(sg)
                wts.append(wt)
        batch = reduced.Batch.pack([dataclasses.replace(sg.log, window=(sg.start, sg.stop)) for sg in segs])
        for i, sg in enumerate(segs):  # the start rule of the twin's replays
            batch.x0[i, 3:] = kinematics.body_rates(*sg.attitude0[:2], *sg.euler_rates0) * batch.free[i]
        return cls(tuple(segs), tuple(wts), batch)

    def residuals(self, vs: Sequence[np.ndarray]) -> list[np.ndarray]:
        params = {k: np.array([_values(v)[k] for v in vs]) for k in reduced.fastsim.PARAM_NAMES}
        traj = reduced.simulate(self.batch, params, reduced.mjcf_constants(), window_only=True)
        out = []
        for b in range(len(vs)):
            parts = []
            for k, (sg, wt) in enumerate(zip(self.segments, self.weights)):
                y = sg.log.attitude[sg.start:sg.stop]
                q = traj[b, k, :sg.rows, :3]
                for j in range(3):
                    if wt[j] > 0:
                        parts.append(wt[j] * (q[1:, j] - y[1:, j]))
            r = np.concatenate(parts)
            out.append(np.where(np.isfinite(r), r, fit.DIVERGED))
        return out


def identify(train: Sequence[Window], validate: Sequence[Window] = (), prior: T.Prior | None = None,
             options: fit.Options = fit.DEFAULTS, progress: fit.Progress | None = None) -> fit.Identification:
    """The paper's NLS-TRR identification of the reduced model (see the module docstring).

    Raises:
        InputError: no training window (field "train").
    """
    if not train:
        raise InputError("train", "one or more windows with free motion", "none")
    prior = prior or fit.handbook_prior()
    report = progress or (lambda stage, n, c: None)
    stage_s: dict[str, float] = {}
    t0 = time.perf_counter()
    reg = fit.global_stage(train, prior, options, report)
    start_rig = T.from_vector(reg.best.x, prior.base)
    v0 = start_from(start_rig, of_rig(start_rig))
    stage_s["regression"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    problem = _Problem.of(train, options.horizon_s)
    free = np.array([n in FREE for n in NAMES])
    lo, hi = np.array([_bounds(n, v)[0] for n, v in zip(NAMES, v0)]), np.array([_bounds(n, v)[1]
                                                                               for n, v in zip(NAMES, v0)])
    v0 = np.clip(v0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    scale = np.maximum(np.abs(v0), 1e-3)
    counter = [0]

    def full(u):
        v = v0.copy()
        v[free] = u
        return v

    def fun(u):
        counter[0] += 1
        r = problem.residuals([full(u)])[0]
        report("refinement", counter[0], 0.5 * float(r @ r))
        return r

    def jac(u):
        h = np.where(u + 1e-4 * scale[free] <= hi[free], 1e-4 * scale[free], -1e-4 * scale[free])
        rs = problem.residuals([full(u)] + [full(u + np.eye(len(u))[k] * h[k]) for k in range(len(u))])
        counter[0] += len(u) + 1
        return np.column_stack([(rs[k + 1] - rs[0]) / h[k] for k in range(len(u))])

    sol = least_squares(fun, v0[free], jac=jac, bounds=(lo[free], hi[free]), x_scale=scale[free], method="trf",
                        max_nfev=200, xtol=1e-8, ftol=1e-8)
    sol.x = full(sol.x)
    stage_s["refinement"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    vals = _values(sol.x)
    p = to_rig(vals, prior.base)
    est = _estimates(sol)
    result = fit.Identification(
        p, "gamma", options.timestep_s, est, tuple(train), tuple(validate),
        fit.score(train, p, options.timestep_s, options.nthread), fit.score(validate, p, options.timestep_s,
                                                                          options.nthread),
        float(sol.cost), counter[0], (fit.Start(f"regression n={reg.best.exponent:g} tau={reg.best.lag_s:g} s",
                                                0.5 * float(problem.residuals([v0])[0] @ problem.residuals([v0])[0]),
                                                float(sol.cost), tuple(float(a) for a in T.to_vector(p))),),
        reg, stage_s, gamma=Gamma(**{n: vals[n] for n in GAMMA_NAMES}),
        reduced_scores=_reduced_scores(sol.x, train))
    stage_s["scores"] = time.perf_counter() - t0
    return result


UNITS = {**reduced.UNITS, "rho": "-"}


def _estimates(sol) -> tuple[fit.Estimate, ...]:
    """The reduced model's fitted terms with Gauss-Newton 95 % intervals (the held ones with none)."""
    jac, r = sol.jac, sol.fun
    cov = np.linalg.pinv(jac.T @ jac, rcond=1e-12) * max(1.0, float(r @ r) / max(1, len(r) - len(FREE)))
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.nan_to_num(cov / np.outer(sd, sd))
    out = []
    for name, v in zip(NAMES, sol.x):
        if name not in FREE:
            out.append(fit.Estimate(name, UNITS[name], float(v), float(v), float(v), math.nan, ("", 0.0)))
            continue
        k = FREE.index(name)
        others = [i for i in range(len(FREE)) if i != k]
        j = others[int(np.argmax(np.abs(corr[k][others])))]
        out.append(fit.Estimate(name, UNITS[name], float(v), float(v - 1.96 * sd[k]), float(v + 1.96 * sd[k]),
                                math.nan, (FREE[j], float(corr[k][j]))))
    return tuple(out)


def _reduced_scores(v: np.ndarray, train: Sequence[Window]) -> tuple[LogScore, ...]:
    """The reduced model's own replays of the training windows, whole (as the twin's are scored)."""
    batch = reduced.Batch.pack([dataclasses.replace(w.log, window=(w.start, w.stop)) for w in train])
    for i, w in enumerate(train):
        batch.x0[i, 3:] = kinematics.body_rates(*w.attitude0[:2], *w.euler_rates0) * batch.free[i]
    params = {k: np.array([_values(v)[k]]) for k in reduced.fastsim.PARAM_NAMES}
    traj = reduced.simulate(batch, params, reduced.mjcf_constants(), window_only=True)
    return tuple(LogScore.of(w.log, slice(w.start, w.stop), traj[0, k, :w.rows, :3]) for k, w in enumerate(train))
