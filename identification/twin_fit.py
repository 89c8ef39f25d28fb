"""Identification of the MuJoCo twin itself from open-loop rig logs.

The parameters are the MJCF's own terms (`twin.calibration.RigParameters`): each rotor's
thrust at the reference speed and the thrust exponent on the commanded speed, the yaw drag
arm per spin direction, the frame's CG as a 3-vector, the pitch ring's CG height, and the
Coulomb and viscous friction of each gimbal axis.  Every candidate is applied to the MjSpec,
compiled, and the windows (`identification.windows`) are replayed by MuJoCo itself with
`mujoco.rollout` (threads), from each window's measured state: the angles, the Euler rates
(the gimbal's hinge velocities), the rotors at their commanded speed; a locked axis is welded
at its reading.  `scipy.optimize.least_squares(method="trf")` fits the weighted angle errors
(reference-fit.md's weights) from several starts.  A term the data do not pin down (`estimates`
flags it) is then held at its prior and the others are refitted (`hold_rule`); a run-level
bootstrap (`bootstrap`) resamples the training windows and refits from the optimum.

Held, with the reason: the inertia (Table 1: attitude data identify the input gain over
inertia only), the motor lag at the MJCF's 0.02 s guess (the windows start after the rotors
settled; a lag fitted here collapses or hurts yaw), the rotor inertia (Table 1), the stops (the
windows end before them).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import threading
import time
import warnings
from collections.abc import Iterator, Sequence

import mujoco
import mujoco.rollout
import numpy as np
from scipy.optimize import least_squares

from quad3dof.identification import scores
from quad3dof.identification.fit import LogScore
from quad3dof.identification.windows import Window
from quad3dof.scenarios import batch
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
#: residual evaluations of the refit after the held terms were put at their priors (from the optimum)
HOLD_NFEV = 10
#: residual evaluations of each bootstrap refit (from the full fit's optimum, one start): a cap, not a
#: budget; on 4 resamples of the 27 windows 8 stopped all 4 short, 16 stopped 2, 40 none (their
#: intervals within 0.3 mm of CG of 16's)
BOOTSTRAP_NFEV = 40
#: the simulated clock at a replay's first row [s]: not 0, so that MuJoCo's reset of a diverged
#: replay (time back to 0, then one step) is told from the replay's own first step
CLOCK0_S = 1.0
#: how MuJoCo's warnings of a diverged simulation begin (mj_checkPos / Vel / Acc)
DIVERGENCE_WARNING = "Nan, Inf or huge value"
#: one thread at a time installs MuJoCo's process-wide warning handler
_WARNING_HANDLER = threading.Lock()
#: the bootstrap's percentile interval [%]
BOOTSTRAP_PERCENTILES = (5.0, 95.0)
#: relative eigenvalue of the scaled normal matrix below which a direction is not determined by the
#: data (a term with a component along it has an unbounded interval); pinv's old rcond was 1e-12
NULL_RCOND = 1e-14
#: squared component along the undetermined directions above which a term is not determined
NULL_COMPONENT = 1e-6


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
    spec, _, axes = model.build_spec("handbook", free=free, parameters=p, visuals=False)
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
                d.time = CLOCK0_S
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
        with _divergence_warnings():
            st, _ = mujoco.rollout.rollout(ms, datas, np.array(states), np.array(ctrls), nstep=nstep,
                                           initial_warmstart=np.zeros((len(ms), ms[0].nv)))
        # a replay that diverged was reset by MuJoCo (its clock goes back to 0 or stops): nan from there on
        clock = CLOCK0_S + np.arange(1, nstep + 1) * timestep_s
        diverged = np.abs(st[:, :, 0] - clock[None]) > 0.5 * timestep_s
        for k, (c, i, rig) in enumerate(where):
            w = windows[i]
            every = _steps(w, timestep_s)
            q = np.tile(w.attitude0, (w.rows, 1))
            for j in range(3):
                if rig.qpos_adr[j] >= 0:  # the state is (time, qpos, qvel, act, ...)
                    q[1:, j] = st[k, every - 1::every, 1 + rig.qpos_adr[j]][:w.rows - 1]
            bad = diverged[k, every - 1::every][:w.rows - 1]
            if bad.any():
                q[1 + int(np.argmax(bad)):] = np.nan
            out[c][i] = q
    return out


@contextlib.contextmanager
def _divergence_warnings() -> Iterator[None]:
    """MuJoCo's divergence warnings ("Nan, Inf or huge value in ...": a candidate far from the
    optimum) kept from the terminal and from MUJOCO_LOG.TXT while candidates are replayed;
    `simulate` marks such a replay nan, which the residuals count as a miss.  Any other MuJoCo
    warning is passed on as a Python warning.  The handler is process-wide, so one thread at a
    time holds it (`_WARNING_HANDLER`); the previous handler is put back."""
    with _WARNING_HANDLER:
        previous = mujoco.get_mju_user_warning()
        caught: list[str] = []
        mujoco.set_mju_user_warning(caught.append)
        try:
            yield
        finally:
            mujoco.set_mju_user_warning(previous)
    for text in dict.fromkeys(caught):
        if not text.startswith(DIVERGENCE_WARNING):
            warnings.warn(f"MuJoCo: {text}", RuntimeWarning, stacklevel=3)


@dataclasses.dataclass(frozen=True)
class TermEstimate:
    """A fitted term with its Gauss-Newton 95 % interval (optimistic: the residuals are serially
    correlated) and why the data do not pin it down on its own ("" when they do).

    Attributes:
        name, unit: the term.
        value: the fitted value (a held term: its prior); ci95: half-width of its interval (inf: not
            determined; 0 for a held term, which was not fitted).
        at_bound: it ended on a bound; correlated_with: the term it correlates most with, and how.
        reason: why it is not identifiable on its own ("" when it is).
        held: it was held at its prior (`hold_rule`), reason says why.
    """

    name: str
    unit: str
    value: float
    ci95: float
    at_bound: bool
    correlated_with: tuple[str, float]
    reason: str
    held: bool = False


#: |correlation| above which two terms are reported as not separable by the data
CORRELATION_LIMIT = 0.95
#: |correlation| above which a term is held at its prior although its interval is narrow (below it,
#: a narrow interval means the data pin the term despite the correlation: the interval includes it)
HOLD_CORRELATION = 0.99


def _wide(t: Term, value: float, ci95: float) -> bool:
    """The interval is wider than half the value (or than a tenth of the term's scale near 0)."""
    return not ci95 < 0.5 * max(abs(value), 0.1 * t.scale)


def estimates(x: np.ndarray, jac: np.ndarray, residuals: np.ndarray,
              free: np.ndarray | None = None) -> tuple[TermEstimate, ...]:
    """Intervals, correlations and identifiability of the terms at a least-squares solution.

    Args:
        x: the full vector (TERMS order); jac: the residuals' Jacobian over the free terms'
            columns; residuals: at x; free: the mask of the fitted terms (None: all).

    Returns:
        the free terms' estimates, in TERMS order.  A term with a component along a direction the
        data do not determine (the scaled normal matrix's null space: no window's replay moves
        it) has an unbounded interval.
    """
    free = np.ones(len(TERMS), bool) if free is None else np.asarray(free, bool)
    terms = [t for t, f in zip(TERMS, free) if f]
    xs = np.asarray(x, float)[free]
    m, n = jac.shape
    scale = np.array([t.scale for t in terms])
    js = jac * scale
    sigma2 = float(residuals @ residuals) / max(1, m - n)
    w, v = np.linalg.eigh(js.T @ js)
    keep = w > NULL_RCOND * max(float(w.max()), 1e-300)
    cov = sigma2 * np.outer(scale, scale) * ((v[:, keep] / w[keep]) @ v[:, keep].T)
    undetermined = (v[:, ~keep] ** 2).sum(axis=1) > NULL_COMPONENT
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.nan_to_num(cov / np.outer(sd, sd))
    out = []
    for k, t in enumerate(terms):
        others = [i for i in range(n) if i != k]
        j = others[int(np.argmax(np.abs(corr[k][others])))] if others else k
        partner = (terms[j].name, float(corr[k][j])) if others else ("", 0.0)
        ci = math.inf if undetermined[k] else 1.96 * float(sd[k])
        at_bound = bool(xs[k] - t.low < 1e-9 * (t.high - t.low) or t.high - xs[k] < 1e-9 * (t.high - t.low))
        reasons = []
        if at_bound:
            reasons.append(f"it sits on a bound [{t.low:g}, {t.high:g}] {t.unit}")
        if not math.isfinite(ci):
            reasons.append("no window's replay determines it (its interval is unbounded)")
        elif _wide(t, float(xs[k]), ci):
            reasons.append(f"its 95 % interval +-{ci:.3g} {t.unit} is wider than half its value")
        if abs(partner[1]) >= CORRELATION_LIMIT:
            reasons.append(f"it correlates at {partner[1]:+.3f} with {partner[0]}")
        out.append(TermEstimate(t.name, t.unit, float(xs[k]), ci, at_bound, partner, "; ".join(reasons)))
    return tuple(out)


def _severity(e: TermEstimate) -> tuple[float, float]:
    """How badly the data miss a flagged term: its interval relative to its value (inf: unbounded),
    then how little its own column explains (1 - |correlation| with its closest partner)."""
    t = TERMS[NAMES.index(e.name)]
    return e.ci95 / max(abs(e.value), 0.1 * t.scale), 1.0 - abs(e.correlated_with[1])


def hold_rule(x: np.ndarray, jac: np.ndarray, residuals: np.ndarray) -> tuple[tuple[str, str], ...]:
    """The terms to hold at their priors, with the reason each, from a solution's Jacobian (all
    TERMS' columns): first every term on a bound; then, one at a time, the term with the widest
    relative interval among those the data cannot pin (`estimates`' flag: an unbounded interval or
    one wider than half the value; or a correlation above HOLD_CORRELATION), the others' estimates
    recomputed without it, until no free term is left that the data cannot pin.  A term
    flagged only through a partner (two terms the data trade off) is thus kept once the partner is
    held; a term flagged only for a correlation between CORRELATION_LIMIT and HOLD_CORRELATION
    stays free (and flagged)."""
    held: list[tuple[str, str]] = []
    free = np.ones(len(TERMS), bool)
    first = estimates(x, jac, residuals)
    for k, e in enumerate(first):
        if e.at_bound:
            held.append((e.name, e.reason))
            free[k] = False
    while free.any():
        flagged = [e for e in estimates(x, jac[:, free], residuals, free)
                   if e.reason and (_wide(TERMS[NAMES.index(e.name)], e.value, e.ci95)
                                    or abs(e.correlated_with[1]) > HOLD_CORRELATION)]
        if not flagged:
            break
        worst = max(flagged, key=_severity)
        held.append((worst.name, worst.reason))
        free[NAMES.index(worst.name)] = False
    return tuple(held)


@dataclasses.dataclass(frozen=True)
class HeldTerm:
    """A term held at its prior because the data cannot pin it.

    Attributes:
        name, unit: the term; prior: the value it is held at (`PRIOR`); fitted: where the fit had
        put it; reason: why (`estimates`' flag).
    """

    name: str
    unit: str
    prior: float
    fitted: float
    reason: str

    def __post_init__(self) -> None:
        if self.name not in NAMES:
            raise InputError("held", f"a term from {', '.join(NAMES)}", self.name)

    @property
    def text(self) -> str:
        """"held at prior <value> <unit>: <reason>"."""
        return f"held at prior {self.prior:.6g} {self.unit}: {self.reason}"


@dataclasses.dataclass(frozen=True)
class Bootstrap:
    """A run-level bootstrap of a twin fit: the training windows drawn with replacement (each
    resample's draw from numpy.random.default_rng(SeedSequence([seed, k]))), the free terms refitted
    from the fit's optimum (one start, max_nfev evaluations), the BOOTSTRAP_PERCENTILES interval.

    Attributes:
        resamples: how many; seed: the seed; max_nfev: each refit's evaluation budget.
        names: the terms resampled (the held ones are not); low, high: their 5 and 95 % values
            [each term's unit].
        values: per resample the refitted terms (names order); draws: per resample the training
            windows drawn (indices into the fit's train).
        elapsed_s: wall time [s].
        capped: the resamples whose refit ended on the max_nfev budget rather than converging.
    """

    resamples: int
    seed: int
    max_nfev: int
    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]
    draws: tuple[tuple[int, ...], ...]
    elapsed_s: float
    capped: int = 0

    def __post_init__(self) -> None:
        if self.resamples < 1:
            raise InputError("resamples", "an integer >= 1", self.resamples)
        if not len(self.low) == len(self.high) == len(self.names) or len(self.values) != self.resamples \
                or len(self.draws) != self.resamples:
            raise InputError("bootstrap", "one low and high per term and one row of values and draws per resample",
                             f"{len(self.names)} names, {len(self.low)} lows, {len(self.values)} rows")

    def interval(self, name: str) -> tuple[float, float] | None:
        """(low, high) of a term, None when it was not resampled (held)."""
        return (self.low[self.names.index(name)], self.high[self.names.index(name)]) if name in self.names else None


@dataclasses.dataclass(frozen=True)
class Unheld:
    """The fit before the held terms were put at their priors (what holding changed).

    Attributes:
        parameters: the fitted terms, none held; cost: its weighted cost;
        scores_train, scores_validate: its fit per window (`LogScore`).
    """

    parameters: RigParameters
    cost: float
    scores_train: tuple[LogScore, ...]
    scores_validate: tuple[LogScore, ...]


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
        terms: every term's estimate (TERMS order; a held one at its prior, held=True).
        held: the terms held at their priors, with the reason; before_hold: the fit before
            holding them (None: nothing held).
        bootstrap: the run-level bootstrap (None: not run).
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
    held: tuple[HeldTerm, ...] = ()
    before_hold: Unheld | None = None
    bootstrap: Bootstrap | None = None


def _residuals(windows: Sequence[Window], predicted: list[np.ndarray],
               counts: Sequence[int] | None = None) -> np.ndarray:
    """The weighted angle errors; a window drawn `counts[i]` times weighs sqrt(counts[i]) (its
    squared errors count that many times)."""
    parts = []
    for i, (w, q) in enumerate(zip(windows, predicted)):
        y = w.log.attitude[w.start:w.stop]
        wt = w.weights() * (math.sqrt(counts[i]) if counts is not None else 1.0)
        for j in range(3):
            if wt[j] > 0:
                parts.append(wt[j] * (q[:, j] - y[:, j]))
    r = np.concatenate(parts)
    return np.where(np.isfinite(r), r, 10.0)


def score(windows: Sequence[Window], predicted: list[np.ndarray]) -> tuple[LogScore, ...]:
    """The fit of each window's replay."""
    return tuple(LogScore.of(w.log, slice(w.start, w.stop), q) for w, q in zip(windows, predicted))


@dataclasses.dataclass(frozen=True)
class _Problem:
    """A least-squares problem over the free terms: the rest stay at x_fixed's values."""

    windows: tuple[Window, ...]
    base: RigParameters
    x_fixed: np.ndarray
    free: np.ndarray
    timestep_s: float
    nthread: int
    fd_step: float
    counts: tuple[int, ...] | None = None

    def full(self, z: np.ndarray) -> np.ndarray:
        x = self.x_fixed.copy()
        x[self.free] = z
        return x

    def residuals(self, zs: list[np.ndarray]) -> list[np.ndarray]:
        pred = simulate(self.windows, [from_vector(self.full(z), self.base) for z in zs], self.timestep_s,
                        self.nthread)
        return [_residuals(self.windows, p, self.counts) for p in pred]

    def solve(self, z0: np.ndarray, max_nfev: int, tol: float, counter: list[int]):
        """scipy's least_squares from z0 (free terms), counting the residual evaluations in counter[0]."""
        terms = [t for t, f in zip(TERMS, self.free) if f]
        lo = np.array([t.low for t in terms])
        hi = np.array([t.high for t in terms])
        scale = np.array([t.scale for t in terms])

        def fun(z):
            counter[0] += 1
            return self.residuals([z])[0]

        def jac(z):
            steps = np.where(z + self.fd_step * scale <= hi, self.fd_step * scale, -self.fd_step * scale)
            zs = [z] + [z + np.eye(len(z))[k] * steps[k] for k in range(len(z))]
            rs = self.residuals(zs)
            return np.column_stack([(rs[k + 1] - rs[0]) / steps[k] for k in range(len(z))])

        return least_squares(fun, np.clip(z0, lo + 1e-12, hi - 1e-12), jac=jac, bounds=(lo, hi), x_scale=scale,
                             method="trf", max_nfev=max_nfev, xtol=tol, ftol=tol)


@dataclasses.dataclass(frozen=True)
class _Start:
    """One start's screening (picklable, for a process pool or a cluster)."""

    problem: _Problem
    x0: np.ndarray
    max_nfev: int
    tol: float


def _screen_start(job: _Start):
    """(least_squares' solution, its residual evaluations) from the start's point."""
    counter = [0]
    sol = job.problem.solve(job.x0, job.max_nfev, job.tol, counter)
    return sol, counter[0]


def _all_terms(x: np.ndarray, free: np.ndarray, fitted: Sequence[TermEstimate],
               held: Sequence[HeldTerm]) -> tuple[TermEstimate, ...]:
    """Every term's estimate in TERMS order: the free ones fitted, the held ones at their prior."""
    by_name = {e.name: e for e in fitted}
    why = {h.name: h.reason for h in held}
    return tuple(by_name[t.name] if f else TermEstimate(t.name, t.unit, float(x[k]), 0.0, False, ("", 0.0),
                                                        why.get(t.name, ""), held=True)
                 for k, (t, f) in enumerate(zip(TERMS, free)))


def fit(train: Sequence[Window], validate: Sequence[Window] = (), base: RigParameters | None = None,
        starts: int = 3, seed: int = 0, timestep_s: float = FIT_TIMESTEP_S, max_nfev: int = 60,
        nthread: int = 2, tol: float = 1e-6, fd_step: float = 0.01, hold: bool = True,
        hold_nfev: int = HOLD_NFEV, jobs: int = 1, executor=None, x0: np.ndarray | None = None) -> TwinFit:
    """Fit the twin's terms to the training windows from `starts` starts (x0, default the prior,
    then log-normal perturbations of it, sd 0.3, seeded), keep the best, score both sets.  With hold,
    the terms `hold_rule` names are then put at their priors and the others refitted from the
    optimum (hold_nfev evaluations); the fit before that is kept in before_hold.  The starts'
    screening runs in `jobs` processes or on `executor` (`scenarios.executors`): the same result.

    Raises:
        InputError: no training window (field "train"), starts < 1 (field "starts"), an x0 that is not
            len(TERMS) finite values (field "x0").
    """
    first = PRIOR.copy() if x0 is None else np.asarray(x0, float)
    if first.shape != PRIOR.shape or not np.isfinite(first).all():
        raise InputError("x0", f"{len(TERMS)} finite values in TERMS order", x0)
    if not train:
        raise InputError("train", "one or more windows with free motion", "none")
    if starts < 1:
        raise InputError("starts", "an integer >= 1", starts)
    base = base or RigParameters.of_spec(model.build_spec("handbook", visuals=False)[0])  # as _compiled: not rig.toml
    lo = np.array([t.low for t in TERMS])
    hi = np.array([t.high for t in TERMS])
    rng = np.random.default_rng(seed)
    counter = [0]
    all_free = np.ones(len(TERMS), bool)
    problem = _Problem(tuple(train), base, PRIOR.copy(), all_free, timestep_s, nthread, fd_step)

    t0 = time.perf_counter()
    costs: list[float] = []
    messages: list[str] = []
    # every start runs SCREEN_NFEV evaluations; the best of them goes on to convergence (a start
    # that ends in another minimum is 10x the best's cost by then: measured on the shared runs)
    x0s = [np.clip(first.copy() if s == 0 else first * np.exp(0.3 * rng.standard_normal(len(first))),
                   lo + 1e-12, hi - 1e-12) for s in range(starts)]
    work = [_Start(problem, x0, min(SCREEN_NFEV, max_nfev) if starts > 1 else max_nfev, tol) for x0 in x0s]
    if starts > 1 and (jobs > 1 or executor is not None):
        done = batch.run_all(_screen_start, work, jobs, executor=executor)
    else:
        done = [_screen_start(w) for w in work]
    screened = []
    for sol, nfev in done:
        counter[0] += nfev
        screened.append(sol)
        costs.append(float(sol.cost))
        messages.append(str(sol.message))
    best = min(screened, key=lambda sol: sol.cost)
    if starts > 1 and best.status == 0:  # the budget ended the screening: go on from the best start
        best = problem.solve(best.x, max_nfev, tol, counter)
        messages.append(str(best.message))
    x, free = np.array(best.x, float), all_free
    fitted = estimates(x, best.jac, best.fun)
    rule = hold_rule(x, best.jac, best.fun) if hold else ()
    names = tuple(n for n in NAMES if n in dict(rule))
    held = tuple(HeldTerm(n, TERMS[NAMES.index(n)].unit, float(PRIOR[NAMES.index(n)]), float(x[NAMES.index(n)]),
                          dict(rule)[n]) for n in names)
    before: Unheld | None = None
    cost = float(best.cost)
    if held:
        unheld = from_vector(x, base)
        before = Unheld(unheld, cost, score(train, simulate(train, [unheld], timestep_s, nthread)[0]),
                        score(validate, simulate(validate, [unheld], timestep_s, nthread)[0]) if validate else ())
        free = np.array([n not in names for n in NAMES])
        x_fixed = np.where(free, x, PRIOR)
        refit = dataclasses.replace(problem, x_fixed=x_fixed, free=free)
        if free.any():
            sol = refit.solve(x_fixed[free], hold_nfev, tol, counter)
            messages.append(f"held at prior ({', '.join(names)}): {sol.message}")
            x, cost = refit.full(sol.x), float(sol.cost)
            fitted = estimates(x, sol.jac, sol.fun, free)
        else:  # nothing left to fit
            x, fitted = x_fixed, ()
            cost = 0.5 * float(np.sum(refit.residuals([x_fixed[free]])[0] ** 2))
    params = from_vector(x, base)
    pred_t = simulate(train, [params], timestep_s, nthread)[0]
    pred_v = simulate(validate, [params], timestep_s, nthread)[0] if validate else []
    return TwinFit(params, timestep_s, tuple(train), tuple(validate), score(train, pred_t),
                   score(validate, pred_v) if validate else (), cost, counter[0], tuple(costs),
                   time.perf_counter() - t0, tuple(messages), _all_terms(x, free, fitted, held), held, before)


@dataclasses.dataclass(frozen=True)
class _Resample:
    """One bootstrap resample's work (picklable, for a process pool)."""

    problem: _Problem
    seed: int
    index: int
    max_nfev: int
    tol: float


def draw(seed: int, index: int, n: int) -> np.ndarray:
    """The windows (indices into n training windows) resample `index` draws with replacement:
    from numpy.random.default_rng(SeedSequence([seed, index])), so a resample does not depend on
    the order the resamples run in, nor on how many processes run them."""
    return np.random.default_rng(np.random.SeedSequence([seed, index])).integers(0, n, n)


def _refit_resample(job: _Resample) -> tuple[tuple[int, ...], tuple[float, ...], bool]:
    """The draw, the free terms refitted on it (each distinct window simulated once, weighted by
    how often it was drawn), and whether the budget ended the refit."""
    p = job.problem
    idx = draw(job.seed, job.index, len(p.windows))
    used, counts = np.unique(idx, return_counts=True)
    sub = dataclasses.replace(p, windows=tuple(p.windows[i] for i in used), counts=tuple(int(c) for c in counts))
    sol = sub.solve(p.x_fixed[p.free], job.max_nfev, job.tol, [0])
    return tuple(int(i) for i in idx), tuple(float(v) for v in sol.x), sol.status == 0


def bootstrap(result: TwinFit, resamples: int, seed: int = 0, jobs: int = 1, max_nfev: int = BOOTSTRAP_NFEV,
              nthread: int = 2, tol: float = 1e-6, fd_step: float = 0.01, executor=None) -> Bootstrap:
    """A run-level bootstrap of a fit: `resamples` draws of its training windows with replacement,
    each refitted from the fit's optimum (its held terms stay at their priors), in `jobs`
    processes or on `executor` (`scenarios.executors`; the same result for any jobs or cluster).

    Raises:
        InputError: resamples < 1 (field "resamples"), jobs < 1 (field "jobs").
    """
    if resamples < 1:
        raise InputError("resamples", "an integer >= 1", resamples)
    if jobs < 1:
        raise InputError("jobs", "an integer >= 1", jobs)
    held = {h.name for h in result.held}
    free = np.array([n not in held for n in NAMES])
    problem = _Problem(result.train, result.parameters, to_vector(result.parameters), free, result.timestep_s,
                       nthread, fd_step)
    t0 = time.perf_counter()
    out = batch.run_all(_refit_resample, [_Resample(problem, seed, k, max_nfev, tol) for k in range(resamples)],
                        jobs, executor=executor)
    values = np.array([v for _, v, _ in out])
    low, high = np.percentile(values, BOOTSTRAP_PERCENTILES, axis=0)
    return Bootstrap(resamples, seed, max_nfev, tuple(n for n in NAMES if n not in held),
                     tuple(float(v) for v in low), tuple(float(v) for v in high),
                     tuple(tuple(v) for _, v, _ in out), tuple(d for d, _, _ in out), time.perf_counter() - t0,
                     sum(1 for _, _, c in out if c))


def _bootstrap_document(b: Bootstrap) -> dict:
    return {"resamples": b.resamples, "seed": b.seed, "max_nfev": b.max_nfev, "elapsed_s": b.elapsed_s,
            "capped": b.capped,
            "percentiles": list(BOOTSTRAP_PERCENTILES),
            "method": "run-level: the training windows drawn with replacement "
                      "(numpy.random.default_rng(SeedSequence([seed, k])) for resample k), the free terms "
                      "refitted from the optimum (one start, max_nfev evaluations)",
            "terms": {n: {"low": lo, "high": hi} for n, lo, hi in zip(b.names, b.low, b.high)},
            "names": list(b.names), "values": [list(v) for v in b.values], "draws": [list(d) for d in b.draws]}


def _moving_document(m: scores.MovingScore) -> dict:
    return {"moving_deg": m.moving_deg, "fit_percent": m.fit_percent, "rmse_deg": m.rmse_deg,
            "moving": [f"{path}: {axis}" for path, axis in m.moving],
            "still": [f"{path}: {axis}" for path, axis in m.still]}


def document(result: TwinFit, skipped: Sequence[tuple[str, str]] = ()) -> dict:
    """The identified rig as a parameter file: `[rig]` (what `twin.calibration.load` reads),
    the fit, the terms (with the held ones and why), the fit before holding, the bootstrap
    intervals, the scores per window, per family and by the moving-axes rule, and the logs left out with the reason."""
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
        "held_at_prior": {h.name: {**dataclasses.asdict(h), "text": h.text} for h in result.held},
        **({"before_hold": {"cost": result.before_hold.cost,
                            "terms": dict(zip(NAMES, (float(v) for v in to_vector(result.before_hold.parameters)))),
                            "families": {"train": scores.family_means(result.train, result.before_hold.scores_train),
                                         "validate": scores.family_means(result.validate,
                                                                  result.before_hold.scores_validate)}}}
           if result.before_hold is not None else {}),
        **({"bootstrap": _bootstrap_document(result.bootstrap)} if result.bootstrap is not None else {}),
        "families": {"train": scores.family_means(result.train, result.scores_train),
                     "validate": scores.family_means(result.validate, result.scores_validate)},
        "moving_axes": {"rule": f"NRMSE fit over the axes whose logged angle moves >= {scores.MOVING_DEG:g} deg in "
                                "the window, RMSE over the others (reference-fit.md)",
                        "train": _moving_document(scores.moving_score(result.scores_train)),
                        **({"validate": _moving_document(scores.moving_score(result.scores_validate))}
                           if result.validate else {})},
        "train": [dataclasses.asdict(s) | {"family": w.family, "ended_by": w.ended_by}
                  for w, s in zip(result.train, result.scores_train)],
        "validate": [dataclasses.asdict(s) | {"family": w.family, "ended_by": w.ended_by}
                     for w, s in zip(result.validate, result.scores_validate)],
        "skipped": [{"path": path, "reason": why} for path, why in skipped],
    }
