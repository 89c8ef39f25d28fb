"""Identification of the MuJoCo twin itself from open-loop rig logs.

The parameters are the MJCF's own terms (`twin.calibration.RigParameters`): each rotor's
thrust at the reference speed and the thrust exponent on the commanded speed, the yaw drag
arm per spin direction, the frame's CG as a 3-vector, the pitch ring's CG height, and the
Coulomb and viscous friction of each gimbal axis.  Every candidate is applied to the MjSpec,
compiled, and the windows (`identification.windows`) are replayed by MuJoCo itself with
`mujoco.rollout` (threads), from each window's measured state: the angles, the Euler rates
(the gimbal's hinge velocities), the rotors at their commanded speed; a locked axis is welded
at its reading.  `scipy.optimize.least_squares(method="trf")` fits the weighted angle errors
(reference-fit.md's weights) from several starts.

Held, with the reason: the inertia (Table 1: attitude data identify the input gain over
inertia only), the motor lag at the MJCF's 0.02 s guess (the windows start after the rotors
settled; a lag fitted here collapses or hurts yaw), the rotor inertia (Table 1), the stops (the
windows end before them).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Sequence

import mujoco
import mujoco.rollout
import numpy as np
from scipy.optimize import least_squares

from quad3dof.identification.fit import LogScore
from quad3dof.identification.windows import Window
from quad3dof.twin import model
from quad3dof.twin.calibration import RigParameters
from quad3dof.twin.errors import InputError
from quad3dof.twin.units import RAD_S_PER_RPM
from quad3dof.twin.variants import AXES

#: the physics step the fit (and the identified twin) runs at [s]: 1 to 10 ms give the same fit
#: within 2 points of NRMSE on every family; 5 ms costs a fifth of 1 ms
FIT_TIMESTEP_S = 0.005
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: residual evaluations every start gets before the best start goes on to convergence
SCREEN_NFEV = 6


@dataclasses.dataclass(frozen=True)
class Term:
    """One fitted parameter: its place in the vector, unit, bounds and scale."""

    name: str
    unit: str
    low: float
    high: float
    scale: float


TERMS: tuple[Term, ...] = (
    *(Term(f"thrust_at_ref_{i}", "N", 0.05, 5.0, 0.3) for i in range(1, 5)),
    Term("thrust_exponent", "-", 1.0, 4.0, 0.5),
    Term("yaw_drag_arm_ccw", "m", 0.001, 0.5, 0.02),
    Term("yaw_drag_arm_cw", "m", 0.001, 0.5, 0.02),
    Term("cg_x", "m", -0.05, 0.05, 0.005),
    Term("cg_y", "m", -0.05, 0.05, 0.005),
    Term("cg_z", "m", -0.06, 0.03, 0.005),
    Term("pitch_ring_cg_z", "m", -0.3, 0.3, 0.03),
    Term("friction_roll", "N m", 0.0, 0.3, 0.01),
    Term("friction_pitch", "N m", 0.0, 0.3, 0.01),
    Term("friction_yaw", "N m", 0.0, 0.3, 0.01),
    Term("damping_roll", "N m s", 0.0, 1.0, 0.03),
    Term("damping_pitch", "N m s", 0.0, 1.0, 0.03),
    Term("damping_yaw", "N m s", 0.0, 2.0, 0.05),
)
NAMES = tuple(t.name for t in TERMS)


def to_vector(p: RigParameters) -> np.ndarray:
    """The fitted terms of a parameter set, in TERMS order."""
    return np.array([*p.thrust_gain, p.thrust_exponent, *p.yaw_drag_arm_m, *p.cg_m, p.pitch_ring_cg_z_m,
                     *p.friction_nm, *p.damping_nms])


def from_vector(x: np.ndarray, base: RigParameters) -> RigParameters:
    """A parameter set from a vector in TERMS order (the held terms from base)."""
    v = [float(a) for a in x]
    return dataclasses.replace(base, thrust_gain=(v[0], v[1], v[2], v[3]), thrust_exponent=v[4],
                               yaw_drag_arm_m=(v[5], v[6]), cg_m=(v[7], v[8], v[9]), pitch_ring_cg_z_m=v[10],
                               friction_nm=(v[11], v[12], v[13]), damping_nms=(v[14], v[15], v[16]))


#: the start point: the reference fit's published values turned into these terms
#: (reference-fit.md, V9 on all 27 windows; a prior, the fit moves it)
PRIOR = np.array([0.639, 0.594, 0.863, 0.802, 2.77, 0.0437, 0.0424, 0.0052, 0.0023, -0.0103, -0.042,
                  0.026, 0.001, 0.019, 0.061, 0.052, 0.205])


def _steps(w: Window, timestep_s: float) -> int:
    n = w.log.sample_time_s / timestep_s
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
        raise InputError("timestep_s", f"a physics step that divides the log's row spacing "
                         f"{w.log.sample_time_s:g} s", timestep_s)
    return int(round(n))


def _compiled(p: RigParameters, free: tuple[str, ...], timestep_s: float) -> tuple[mujoco.MjModel, model.Rig]:
    spec, _, axes = model.build_spec("nominal", free=free, parameters=p, visuals=False)
    spec.option.timestep = timestep_s
    m = spec.compile()
    return m, model.rig_from_model(m, "identified", axes)


def simulate(windows: Sequence[Window], candidates: Sequence[RigParameters], timestep_s: float = FIT_TIMESTEP_S,
             nthread: int = 2) -> list[list[np.ndarray]]:
    """The twin's angles over each window for each candidate: out[c][w] is (rows, 3) [rad] at
    the window's rows.  MuJoCo itself, via mujoco.rollout: one model per candidate and set of
    free axes, compiled from the MjSpec with the candidate applied (`model.build_spec`); a
    locked axis is welded at its reading at the window's start (the body's quaternion)."""
    out: list[list[np.ndarray]] = [[np.empty(0)] * len(windows) for _ in candidates]
    patterns = sorted({w.log.free for w in windows}, key=lambda f: (len(f), [AXES.index(a) for a in f]))
    for free in patterns:
        idx = [i for i, w in enumerate(windows) if w.log.free == free]
        nstep = max(_steps(windows[i], timestep_s) * (windows[i].rows - 1) for i in idx)
        ms, states, ctrls, where = [], [], [], []
        for c, p in enumerate(candidates):
            m0, rig = _compiled(p, free, timestep_s)
            d = mujoco.MjData(m0)
            for i in idx:
                w = windows[i]
                m = copy.copy(m0)
                for j, axis in enumerate(AXES):
                    if rig.qpos_adr[j] < 0 and w.attitude0[j]:
                        body, ax = model.LOCKED_BODY[axis]
                        half = 0.5 * float(w.attitude0[j])
                        m.body_quat[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)] = \
                            [math.cos(half)] + [math.sin(half) * v for v in ax]
                mujoco.mj_resetData(m, d)
                for j in range(3):
                    if rig.qpos_adr[j] >= 0:
                        d.qpos[rig.qpos_adr[j]] = w.attitude0[j]
                        d.qvel[rig.dof_adr[j]] = w.euler_rates0[j]
                if w.log.omega_rpm is None:
                    raise InputError(w.log.source, "rotor commands to replay", "a log without them")
                cmd = w.log.omega_rpm[w.start] * RAD_S_PER_RPM  # open-loop logs: constant commands
                u = np.zeros(m.nu)
                for r in range(4):
                    d.qvel[rig.rotor_dof_adr[r]] = cmd[r]
                    u[rig.thrust_act[r]] = rig.rotors.ctrl(cmd[r])
                    u[rig.spin_act[r]] = cmd[r]
                    if m.na:
                        d.act[m.actuator_actadr[rig.thrust_act[r]]] = rig.rotors.ctrl(cmd[r])
                state = np.empty(mujoco.mj_stateSize(m, STATE))
                mujoco.mj_getState(m, d, state, STATE)
                ms.append(m)
                states.append(state)
                ctrls.append(u[None])
                where.append((c, i, rig))
        datas = [mujoco.MjData(ms[0]) for _ in range(nthread)]
        st, _ = mujoco.rollout.rollout(ms, datas, np.array(states), np.array(ctrls), nstep=nstep,
                                       initial_warmstart=np.zeros((len(ms), ms[0].nv)))
        for k, (c, i, rig) in enumerate(where):
            w = windows[i]
            every = _steps(w, timestep_s)
            q = np.tile(w.attitude0, (w.rows, 1))
            for j in range(3):
                if rig.qpos_adr[j] >= 0:  # the state is (time, qpos, qvel, act, ...)
                    q[1:, j] = st[k, every - 1::every, 1 + rig.qpos_adr[j]][:w.rows - 1]
            out[c][i] = q
    return out


@dataclasses.dataclass(frozen=True)
class TermEstimate:
    """A fitted term with its Gauss-Newton 95 % interval (optimistic: the residuals are serially
    correlated) and why the data do not pin it down on its own ("" when they do).

    Attributes:
        name, unit: the term.
        value: the fitted value; ci95: half-width of its interval (inf: not determined).
        at_bound: it ended on a bound; correlated_with: the term it correlates most with, and how.
        reason: why it is not identifiable on its own ("" when it is).
    """

    name: str
    unit: str
    value: float
    ci95: float
    at_bound: bool
    correlated_with: tuple[str, float]
    reason: str


#: |correlation| above which two terms are reported as not separable by the data
CORRELATION_LIMIT = 0.95


def estimates(x: np.ndarray, jac: np.ndarray, residuals: np.ndarray) -> tuple[TermEstimate, ...]:
    """Intervals, correlations and identifiability of the terms at a least-squares solution."""
    m, n = jac.shape
    sigma2 = float(residuals @ residuals) / max(1, m - n)
    cov = sigma2 * np.linalg.pinv(jac.T @ jac, rcond=1e-12)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.nan_to_num(cov / np.outer(sd, sd))
    out = []
    for k, t in enumerate(TERMS):
        others = np.abs(np.delete(corr[k], k))
        j = int(np.argmax(others))
        partner = [o.name for i, o in enumerate(TERMS) if i != k][j]
        ci = 1.96 * float(sd[k])
        at_bound = bool(x[k] - t.low < 1e-9 * (t.high - t.low) or t.high - x[k] < 1e-9 * (t.high - t.low))
        reasons = []
        if at_bound:
            reasons.append(f"it sits on a bound [{t.low:g}, {t.high:g}] {t.unit}")
        if not ci < 0.5 * max(abs(float(x[k])), 0.1 * t.scale):
            reasons.append(f"its 95 % interval +-{ci:.3g} {t.unit} is wider than half its value")
        if others[j] >= CORRELATION_LIMIT:
            reasons.append(f"it correlates at {float(corr[k][[i for i in range(n) if i != k][j]]):+.3f} with "
                           f"{partner}")
        out.append(TermEstimate(t.name, t.unit, float(x[k]), ci, at_bound,
                                (partner, float(corr[k][[i for i in range(n) if i != k][j]])), "; ".join(reasons)))
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class TwinFit:
    """An identified twin.

    Attributes:
        parameters: the fitted MJCF terms (with the held ones).
        timestep_s: the physics step it was fitted at (the twin runs at it) [s].
        train: the windows fitted; validate: the windows scored only.
        scores_train, scores_validate: fit per window over the window (`LogScore`).
        cost: the weighted least-squares cost; nfev: residual evaluations over all starts.
        starts: the cost each start reached in its screening (the best went on).
        elapsed_s: fitting time [s].
    """

    parameters: RigParameters
    timestep_s: float
    train: tuple[Window, ...]
    validate: tuple[Window, ...]
    scores_train: tuple[LogScore, ...]
    scores_validate: tuple[LogScore, ...]
    cost: float
    nfev: int
    starts: tuple[float, ...]
    elapsed_s: float
    messages: tuple[str, ...] = ()
    terms: tuple[TermEstimate, ...] = ()


def _residuals(windows: Sequence[Window], predicted: list[np.ndarray]) -> np.ndarray:
    parts = []
    for w, q in zip(windows, predicted):
        y = w.log.attitude[w.start:w.stop]
        wt = w.weights()
        for j in range(3):
            if wt[j] > 0:
                parts.append(wt[j] * (q[:, j] - y[:, j]))
    r = np.concatenate(parts)
    return np.where(np.isfinite(r), r, 10.0)


def score(windows: Sequence[Window], predicted: list[np.ndarray]) -> tuple[LogScore, ...]:
    """The fit of each window's replay."""
    return tuple(LogScore.of(w.log, slice(w.start, w.stop), q) for w, q in zip(windows, predicted))


def fit(train: Sequence[Window], validate: Sequence[Window] = (), base: RigParameters | None = None,
        starts: int = 3, seed: int = 0, timestep_s: float = FIT_TIMESTEP_S, max_nfev: int = 60,
        nthread: int = 2, tol: float = 1e-6, fd_step: float = 0.01) -> TwinFit:
    """Fit the twin's terms to the training windows from `starts` starts (the prior, then
    log-normal perturbations of it, sd 0.3, seeded), keep the best, score both sets.

    Raises:
        InputError: no training window (field "train"), starts < 1 (field "starts").
    """
    if not train:
        raise InputError("train", "one or more windows with free motion", "none")
    if starts < 1:
        raise InputError("starts", "an integer >= 1", starts)
    base = base or RigParameters.of_spec(model.build_spec("nominal", visuals=False)[0])
    lo = np.array([t.low for t in TERMS])
    hi = np.array([t.high for t in TERMS])
    scale = np.array([t.scale for t in TERMS])
    rng = np.random.default_rng(seed)
    counter = {"nfev": 0}

    def residuals_of(xs: list[np.ndarray]) -> list[np.ndarray]:
        pred = simulate(train, [from_vector(x, base) for x in xs], timestep_s, nthread)
        return [_residuals(train, p) for p in pred]

    def fun(x):
        counter["nfev"] += 1
        return residuals_of([x])[0]

    def jac(x):
        steps = np.where(x + fd_step * scale <= hi, fd_step * scale, -fd_step * scale)
        xs = [x] + [x + np.eye(len(x))[k] * steps[k] for k in range(len(x))]
        rs = residuals_of(xs)
        return np.column_stack([(rs[k + 1] - rs[0]) / steps[k] for k in range(len(x))])

    t0 = time.perf_counter()
    costs: list[float] = []
    messages: list[str] = []
    # every start runs SCREEN_NFEV evaluations; the best of them goes on to convergence (a start
    # that ends in another minimum is 10x the best's cost by then: measured on the shared runs)
    screened = []
    for s in range(starts):
        x0 = PRIOR.copy() if s == 0 else PRIOR * np.exp(0.3 * rng.standard_normal(len(PRIOR)))
        x0 = np.clip(x0, lo + 1e-12, hi - 1e-12)
        sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), x_scale=scale, method="trf",
                            max_nfev=min(SCREEN_NFEV, max_nfev) if starts > 1 else max_nfev, xtol=tol, ftol=tol)
        screened.append(sol)
        costs.append(float(sol.cost))
        messages.append(str(sol.message))
    best = min(screened, key=lambda sol: sol.cost)
    if starts > 1 and best.status == 0:  # the budget ended the screening: go on from the best start
        best = least_squares(fun, np.clip(best.x, lo + 1e-12, hi - 1e-12), jac=jac, bounds=(lo, hi), x_scale=scale,
                             method="trf", max_nfev=max_nfev, xtol=tol, ftol=tol)
        messages.append(str(best.message))
    params = from_vector(best.x, base)
    terms = estimates(best.x, best.jac, best.fun)
    pred_t = simulate(train, [params], timestep_s, nthread)[0]
    pred_v = simulate(validate, [params], timestep_s, nthread)[0] if validate else []
    return TwinFit(params, timestep_s, tuple(train), tuple(validate), score(train, pred_t),
                   score(validate, pred_v) if validate else (), float(best.cost), counter["nfev"], tuple(costs),
                   time.perf_counter() - t0, tuple(messages), terms)


def family_means(windows: Sequence[Window], scores: Sequence[LogScore]) -> dict[str, dict[str, float]]:
    """Mean NRMSE fit [%] per family and moving axis (the axes the family's rig frees)."""
    out: dict[str, dict[str, list[float]]] = {}
    for w, s in zip(windows, scores):
        for axis, v in s.fit_percent.items():
            if math.isfinite(v):
                out.setdefault(w.family, {}).setdefault(axis, []).append(v)
    return {f: {a: float(np.mean(v)) for a, v in axes.items()} for f, axes in out.items()}


def document(result: TwinFit, skipped: Sequence[tuple[str, str]] = ()) -> dict:
    """The identified rig as a parameter file: `[rig]` (what `twin.calibration.load` reads),
    the fit, the scores per window and per family, and the logs left out with the reason."""
    p = result.parameters
    return {
        "rig": {**dataclasses.asdict(p), "timestep_s": result.timestep_s},
        "fit": {"method": "scipy.optimize.least_squares, trf, on mujoco.rollout replays of the windows",
                "terms": list(NAMES), "units": [t.unit for t in TERMS], "cost": result.cost, "nfev": result.nfev,
                "starts": list(result.starts), "elapsed_s": result.elapsed_s,
                "held": "inertia (Table 1: only input gain over inertia is identifiable), motor lag, rotor "
                        "inertia, stops (the windows end before them)",
                "train": [w.log.source for w in result.train], "validate": [w.log.source for w in result.validate]},
        "terms": {e.name: dataclasses.asdict(e) for e in result.terms},
        "families": {"train": family_means(result.train, result.scores_train),
                     "validate": family_means(result.validate, result.scores_validate)},
        "train": [dataclasses.asdict(s) | {"family": w.family, "ended_by": w.ended_by}
                  for w, s in zip(result.train, result.scores_train)],
        "validate": [dataclasses.asdict(s) | {"family": w.family, "ended_by": w.ended_by}
                     for w, s in zip(result.validate, result.scores_validate)],
        "skipped": [{"path": path, "reason": why} for path, why in skipped],
    }
