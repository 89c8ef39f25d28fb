"""The identification of the twin: its terms (`identification.terms`) from open-loop windows.

Three stages, none of which needs a start value from anywhere but the MJCF:

1. regression (`identification.regression`): the equation error on MuJoCo's inverse dynamics,
   a linear least-squares problem per (thrust exponent, motor lag) on a grid, with the generic
   prior as extra rows: global in the two nonlinear terms, convex in the rest;
2. screening: the regression's best point and the best of each thrust-exponent band
   (`starting_points`) each start the output-error fit for a few evaluations, on MuJoCo; the
   better half goes on for as many again, until one is left (successive halving);
3. refinement: the best screened start goes on to convergence.

The output error is the twin's own open-loop replay (`identification.replay`, MuJoCo through
`mujoco.rollout`) of each window in segments of the horizon (`windows.segments`) against the
logged angles, weighted per window and axis by 1 / (REL_ERROR max(std(y), 5 deg)) and by
sqrt(dt / CORRELATION_S) per row (errors correlate over about CORRELATION_S, so that many rows
count as one), plus the prior's residuals (`terms.Prior.residuals`).  The result is the
posterior mode; a term the windows do not inform stays near its prior and says so
(`Estimate.prior_share`).  `scipy.optimize.least_squares(method="trf")` minimises it in the
terms' fitted coordinates (log for positive terms), the Jacobian by forward differences
evaluated as one batched rollout.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares

from quad3dof.identification import bands, identifiability, regression, replay, terms as T, windows as W
from quad3dof.identification.scores import LogScore
from quad3dof.identification.windows import Window
from quad3dof.twin.calibration import RigParameters
from quad3dof.core.errors import InputError
from quad3dof.twin.gamma import Gamma
from quad3dof.twin.variants import AXES

#: the physics step of the fit's replays (and of the identified twin) [s]
TIMESTEP_S = 0.005
#: the weighted error scale: 5 % of a window's spread per axis
REL_ERROR = 0.05
#: rows within this much time count as one measurement of the replay error [s]
CORRELATION_S = 0.1
#: a replay that diverged counts as this many error scales per row
DIVERGED = 10.0
#: the stage names, in order
STAGES = ("regression", "screening", "refinement", "scores")
#: the factors of the scale moves tried after the refinement (`terms.scale_move`), and how many rounds
SCALE_FACTORS = (0.8, 0.9, 1.1, 1.25)
SCALE_ROUNDS = 2
#: the best scale move is refined when its cost is below this multiple of the refined one (a straight
#: move along a curved valley lands on its wall), and kept when the refinement ends lower
SCALE_WALL = 1.25

Progress = Callable[[str, int, float], None]


@dataclasses.dataclass(frozen=True)
class Options:
    """How to fit.

    Attributes:
        timestep_s: MuJoCo's step in the replays [s].
        horizon_s: the replay horizon: the first this much of each window is fitted (None: whole) [s].
        starts: how many points of the regression start the output-error fit (`starting_points`).
        screen_nfev: evaluations each start gets per round of the screening (successive halving:
            the better half of the starts gets as many again, until one is left).
        max_nfev: evaluations of the refinement.
        nthread: MuJoCo rollout threads.
        fd_step: forward-difference step in each term's fitted coordinate, times its prior sd.
        tol: least_squares' xtol and ftol.
    """

    timestep_s: float = TIMESTEP_S
    horizon_s: float | None = W.HORIZON_S
    starts: int = 4
    screen_nfev: int = 4
    max_nfev: int = 40
    nthread: int = 2
    fd_step: float = 0.02
    tol: float = 1e-5

    def __post_init__(self) -> None:
        if not 0 < self.timestep_s <= 0.01:
            raise InputError("timestep_s", "a physics step in (0, 0.01] s", self.timestep_s)
        if self.horizon_s is not None and not self.horizon_s > 0:
            raise InputError("horizon_s", "a horizon > 0 s (or none)", self.horizon_s)
        for name in ("starts", "max_nfev", "nthread"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(name, "an integer >= 1", v)
        if isinstance(self.screen_nfev, bool) or not isinstance(self.screen_nfev, int) or self.screen_nfev < 0:
            raise InputError("screen_nfev", "an integer >= 0", self.screen_nfev)


#: the default options (frozen: one shared value)
DEFAULTS = Options()


@dataclasses.dataclass(frozen=True)
class Estimate:
    """One term of the identified twin.

    Attributes:
        name, unit: the term; value: its posterior mode [unit].
        low, high: its 95 % interval [unit] (Gauss-Newton, in the fitted coordinate).
        prior_share: posterior sd over prior sd (fitted coordinate): near 1 the windows did not
            inform the term and its prior holds it; near 0 the data pin it.
        correlated_with: the term it correlates with most, and the correlation.
    """

    name: str
    unit: str
    value: float
    low: float
    high: float
    prior_share: float
    correlated_with: tuple[str, float]

    #: above this prior share a term is reported as held by its prior
    PRIOR_HELD = 0.7

    @property
    def held_by_prior(self) -> bool:
        return self.prior_share > self.PRIOR_HELD

    @property
    def reason(self) -> str:
        """Why the term is not set by the data ("" when it is)."""
        if self.held_by_prior:
            return (f"the windows hardly inform it: its interval is {100 * self.prior_share:.0f} % of the prior's, "
                    f"so the prior holds it")
        return ""


@dataclasses.dataclass(frozen=True)
class Start:
    """One start of the output-error fit.

    Attributes:
        origin: where it came from ("regression n=2.4 tau=0.03 s", "handbook").
        cost0: its cost before fitting; cost: after screening (or refinement for the best).
        x: its term values after screening [TERMS order].
    """

    origin: str
    cost0: float
    cost: float
    x: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Identification:
    """An identified twin: the one result of `identify`.

    Attributes:
        parameters: the identified MJCF terms (with the anchor and the stops).
        method: how it was found ("twin": this module; "gamma": the paper's reduced model).
        timestep_s: the physics step it was fitted at [s] (the twin runs at it).
        estimates: every term (TERMS order).
        train, validate: the windows fitted and the windows only scored.
        scores_train, scores_validate: their whole-window replays' scores.
        cost: the final weighted cost (data and prior); nfev: residual evaluations in all.
        starts: the output-error starts, in the order screened; regression: the grid stage.
        stage_s: wall time of each stage [s].
        gamma: the reduced model fitted (method "gamma"; None: compute it from the twin, `gamma.of_rig`).
        reduced_scores: that reduced model's own replays of the training windows (method "gamma").
        unpinned: the combinations of terms the training windows do not pin, each with the
            experiment that would (`identifiability`).
        posterior: the terms' posterior covariance (`bands`: the prediction bands; None: method "gamma").
    """

    parameters: RigParameters
    method: str
    timestep_s: float
    estimates: tuple[Estimate, ...]
    train: tuple[Window, ...]
    validate: tuple[Window, ...]
    scores_train: tuple[LogScore, ...]
    scores_validate: tuple[LogScore, ...]
    cost: float
    nfev: int
    starts: tuple[Start, ...]
    regression: regression.Regression | None
    stage_s: dict[str, float]
    gamma: Gamma | None = None
    reduced_scores: tuple[LogScore, ...] = ()
    unpinned: tuple[identifiability.Unpinned, ...] = ()
    posterior: bands.Posterior | None = None

    @property
    def elapsed_s(self) -> float:
        return float(sum(self.stage_s.values()))

    def estimate(self, name: str) -> Estimate:
        for e in self.estimates:
            if e.name == name:
                return e
        raise InputError("term", f"one of {', '.join(T.NAMES)}", name)


def weights(w: Window) -> np.ndarray:
    """(3,) residual weight per row of a window's axis (0 on a locked axis; see the module docstring)."""
    y = w.log.attitude[w.start:w.stop]
    floor = math.radians(W.WEIGHT_FLOOR_DEG)
    per_row = math.sqrt(w.log.sample_time_s / CORRELATION_S)
    return np.where(w.free_mask, per_row / (REL_ERROR * np.maximum(y.std(axis=0), floor)), 0.0)


#: the prior sd of a segment's start state about the measured one: angles (the AHRS's noise and
#: quantisation, a held sample) [rad] and Euler rates (the gyro bias left after its correction,
#: noise: the sample logs' start rates are off by 0.1-0.3 deg/s) [rad/s]
START_ANGLE_SD_RAD = math.radians(0.1)
START_RATE_SD_RAD_S = math.radians(1.0)


@dataclasses.dataclass(frozen=True)
class StartStates:
    """Each segment's start state estimated with the terms, to first order: a segment's replay
    error r (weighted) with its start moved by u prior sds is r + S u, so the best u is
    G r with G = -(S^T S + I)^-1 S^T; the data residuals are then r + S G r and u itself (its prior).

    Attributes:
        sensitivities: per segment S, (residuals, 2 x free axes) (`start_states`).
        gains: per segment G, (2 x free axes, residuals).
    """

    sensitivities: tuple[np.ndarray, ...]
    gains: tuple[np.ndarray, ...]

    @classmethod
    def of(cls, sensitivities: Sequence[np.ndarray]) -> StartStates:
        gains = [-np.linalg.solve(s.T @ s + np.eye(s.shape[1]), s.T) for s in sensitivities]
        return cls(tuple(np.asarray(s) for s in sensitivities), tuple(gains))

    def apply(self, k: int, r: np.ndarray) -> np.ndarray:
        """Segment k's residuals r with its start state at its best: (r + S u, u)."""
        u = self.gains[k] @ r
        return np.concatenate([r + self.sensitivities[k] @ u, u])


@dataclasses.dataclass(frozen=True)
class Problem:
    """The output-error problem: the segments of the training windows, their weights, the prior, and
    (once estimated, `with_start_states`) the segments' start states; the vector is the terms'
    fitted coordinates."""

    segments: tuple[Window, ...]
    weights: tuple[np.ndarray, ...]
    prior: T.Prior
    options: Options
    starts: StartStates | None = None

    @classmethod
    def of(cls, train: Sequence[Window], prior: T.Prior, options: Options) -> Problem:
        segs, wts = [], []
        for w in train:
            wt = weights(w)
            for sg in W.segments(w, options.horizon_s):
                segs.append(sg)
                wts.append(wt)
        return cls(tuple(segs), tuple(wts), prior, options)

    def candidates(self, zs: Sequence[np.ndarray]) -> list[RigParameters | None]:
        out: list[RigParameters | None] = []
        for z in zs:
            try:
                p = T.from_vector(T.from_z(z), self.prior.base)
                p.apply_check()
                out.append(p)
            except InputError:  # not a physical rig: counted as a miss
                out.append(None)
        return out

    def n_data(self) -> int:
        """How many data residuals there are (the prior's follow): the replay errors and, with the
        start states estimated, their offsets."""
        free = [int(np.count_nonzero(wt > 0)) for wt in self.weights]
        return sum((s.rows - 1) * n + (2 * n if self.starts else 0) for s, n in zip(self.segments, free))

    def with_start_states(self, z: np.ndarray) -> Problem:
        """The problem with each segment's start state estimated along with the terms (`StartStates`),
        its sensitivities from replays at z with each free axis's start angle and rate moved by
        their prior sd (at the nearest physical rig, `terms.physical`)."""
        p = T.from_vector(T.physical(T.from_z(z), self.prior), self.prior.base)
        moved, where = [], []
        for k, (sg, wt) in enumerate(zip(self.segments, self.weights)):
            for j in np.flatnonzero(wt > 0):
                for kind, sd in ((0, START_ANGLE_SD_RAD), (3, START_RATE_SD_RAD_S)):
                    off = np.zeros(6)
                    off[kind + j] = sd
                    moved.append(dataclasses.replace(sg, start_offset=tuple(off)))
                    where.append(k)
        q = replay.simulate(list(self.segments) + moved, [p], self.options.timestep_s, self.options.nthread)[0]
        base = q[:len(self.segments)]
        cols: list[list[np.ndarray]] = [[] for _ in self.segments]
        for k, qm in zip(where, q[len(self.segments):]):
            wt = self.weights[k]
            d = np.nan_to_num(qm - base[k])
            cols[k].append(np.concatenate([wt[j] * d[1:, j] for j in range(3) if wt[j] > 0]))
        return dataclasses.replace(self, starts=StartStates.of([np.column_stack(c) for c in cols]))

    def residuals(self, zs: Sequence[np.ndarray]) -> list[np.ndarray]:
        cands = self.candidates(zs)
        ok = [k for k, p in enumerate(cands) if p is not None]
        sims = replay.simulate(self.segments, [p for p in cands if p is not None], self.options.timestep_s,
                               self.options.nthread) if ok else []
        by = dict(zip(ok, sims))
        out = []
        for c, z in enumerate(zs):
            sim = by.get(c)
            parts, offsets = [], []
            for k, (s, wt) in enumerate(zip(self.segments, self.weights)):
                y = s.log.attitude[s.start:s.stop]
                q = sim[k] if sim is not None else np.full_like(y, np.nan)
                r = np.concatenate([wt[j] * (q[1:, j] - y[1:, j]) for j in range(3) if wt[j] > 0])
                finite = bool(np.isfinite(r).all())
                r = np.where(np.isfinite(r), r, DIVERGED)
                if self.starts is None:
                    parts.append(r)
                elif not finite:  # a diverged replay keeps its whole penalty: no start explains it
                    parts.append(r)
                    offsets.append(np.zeros(self.starts.gains[k].shape[0]))
                else:
                    both = self.starts.apply(k, r)
                    parts.append(both[:len(r)])
                    offsets.append(both[len(r):])
            out.append(np.concatenate(parts + offsets + [self.prior.residuals(z)]))
        return out

    def cost(self, z: np.ndarray) -> float:
        r = self.residuals([z])[0]
        return 0.5 * float(r @ r)

    def effective_measurements(self) -> float:
        """How many independent measurements the data residuals hold: each free axis's replayed time
        over CORRELATION_S."""
        return float(sum((sg.rows - 1) * sg.log.sample_time_s / CORRELATION_S * int(np.count_nonzero(wt > 0))
                         for sg, wt in zip(self.segments, self.weights)))

    def error_scale(self, z: np.ndarray) -> float:
        """The data's error scale at z relative to the error model (>= 1): sqrt(2 data cost / effective
        measurements)."""
        r = self.residuals([z])[0][:self.n_data()]
        return max(1.0, math.sqrt(float(r @ r) / max(self.effective_measurements(), 1.0)))

    def scaled(self, factor: float) -> Problem:
        """The problem with the error model's scale times factor (the data residuals over it)."""
        starts = None if self.starts is None else StartStates.of([v / factor for v in self.starts.sensitivities])
        return dataclasses.replace(self, weights=tuple(wt / factor for wt in self.weights), starts=starts)

    def solve(self, z0: np.ndarray, max_nfev: int, counter: list[int],
              progress: Callable[[int, float], None] | None = None):
        """least_squares from z0, counting the residual evaluations in counter[0]; the Jacobian by
        forward differences, every term's step in one batched rollout."""
        lo, hi = T.bounds_z()
        sd = self.prior.sd
        steps = self.options.fd_step * sd
        best = [math.inf]

        def fun(z):
            counter[0] += 1
            r = self.residuals([z])[0]
            best[0] = min(best[0], 0.5 * float(r @ r))
            if progress is not None:
                progress(counter[0], best[0])
            return r

        def jac(z):
            h = np.where(z + steps <= hi, steps, -steps)
            zs = [z] + [z + np.eye(len(z))[k] * h[k] for k in range(len(z))]
            rs = self.residuals(zs)
            counter[0] += len(zs)
            if progress is not None:
                progress(counter[0], best[0])
            return np.column_stack([(rs[k + 1] - rs[0]) / h[k] for k in range(len(z))])

        z0 = np.clip(z0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
        return least_squares(fun, z0, jac=jac, bounds=(lo, hi), x_scale=sd, method="trf", max_nfev=max_nfev,
                             xtol=self.options.tol, ftol=self.options.tol)


def handbook_prior() -> T.Prior:
    """The generic prior: centred on the handbook MJCF's values (`terms.Prior.handbook`)."""
    from quad3dof.twin import model

    return T.Prior.handbook(RigParameters.of_spec(model.build_spec("handbook")[0]))


def global_stage(train: Sequence[Window], prior: T.Prior, options: Options, report: Progress) -> regression.Regression:
    """The regression stage (`identification.regression`), reporting its progress as "regression"."""
    report("regression", 0, math.nan)
    return regression.regress(train, prior, options.timestep_s, progress=lambda n: report("regression", n, math.nan))


def _scale_moves(problem: Problem, sol, options: Options, counter: list[int], progress: Callable[[int, float], None]):
    """The refinement continued across the roll and yaw scale valleys (`terms.scale_move`): the
    moves of every factor evaluated as one batch; the best, when it is within SCALE_WALL of the
    cost, refined again and kept if it ends lower; up to SCALE_ROUNDS times.  On synthetic rigs the
    refinement stops in these valleys (seed 10: cost 19.2 with the roll inertia and the roll pair's
    thrust 22 % low together; the 1.1 move, 19.3, refined: 12.0)."""
    for _ in range(SCALE_ROUNDS):
        x = T.from_z(sol.x)
        zs = [T.to_z(T.physical(T.scale_move(x, axis, f), problem.prior)) for axis in T.SCALE_AXES
              for f in SCALE_FACTORS]
        rs = problem.residuals(zs)
        counter[0] += len(zs)
        costs = [0.5 * float(r @ r) for r in rs]
        k = int(np.argmin(costs))
        progress(counter[0], min(float(sol.cost), costs[k]))
        if not costs[k] < SCALE_WALL * float(sol.cost):
            break
        moved = problem.solve(zs[k], options.max_nfev, counter, progress)
        if not moved.cost < sol.cost:
            break
        sol = moved
    return sol


#: the thrust-exponent bands the starts come from: the regression's best point, then the best point of
#: each band it is not in (where the equation error is flat in the exponent, the starts still span it)
EXPONENT_BANDS = ((1.4, 2.0), (2.0, 2.6), (2.6, 3.2), (3.2, 3.61))


def starting_points(reg: regression.Regression, k: int) -> list[regression.GridPoint]:
    """Up to k starts: the regression's best point, then the best of each exponent band not yet
    represented, in the order of their cost."""
    out = [reg.best]
    for lo, hi in EXPONENT_BANDS:
        if len(out) >= k:
            break
        if any(lo <= g.exponent < hi for g in out):
            continue
        band = [g for g in reg.points if lo <= g.exponent < hi]
        if band:
            out.append(min(band, key=lambda g: g.cost))
    return out


def posterior_covariance(jac: np.ndarray, residuals: np.ndarray, n_data: int) -> np.ndarray:
    """The posterior covariance at a solution, in the fitted coordinates: (J^T J)^-1 of the whole
    residual (data and prior), the data weighted as the fit weighted them (their error scale set
    from the best start's misfit, `Problem.error_scale`), times the data's chi-square over their
    rows less the terms where that passes 1 (with that weighting it rarely does)."""
    cov = np.linalg.pinv(jac.T @ jac, rcond=1e-12)
    data = residuals[:n_data]
    dof = max(1, n_data - jac.shape[1])
    cov = cov * max(1.0, float(data @ data) / dof)
    return (cov + cov.T) / 2.0


def calibrated(posterior: bands.Posterior, train: Sequence[Window], p: RigParameters, prior: T.Prior,
               options: Options) -> bands.Posterior:
    """The posterior with its band factor (`bands.calibration_scale`) from the training windows'
    whole replays by an ensemble drawn at unit spread (the seeded `bands.draws`)."""
    runs = replay.simulate(train, bands.draws(p, posterior, prior), options.timestep_s, options.nthread)
    logged, replays = [], []
    for i, w in enumerate(train):
        cols = [j for j, a in enumerate(AXES) if a in w.log.free]
        logged.append(w.log.attitude[w.start + 1:w.stop, cols])  # row 0: the measured start
        replays.append([r[i][1:, cols] for r in runs])
    return dataclasses.replace(posterior, band_scale=bands.calibration_scale(logged, replays))


def estimates(z: np.ndarray, jac: np.ndarray, residuals: np.ndarray, prior: T.Prior, n_data: int
              ) -> tuple[Estimate, ...]:
    """The terms' posterior modes, 95 % intervals (`posterior_covariance`) and prior shares at a
    solution."""
    cov = posterior_covariance(jac, residuals, n_data)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.nan_to_num(cov / np.outer(sd, sd))
    out = []
    x = T.from_z(z)
    for k, t in enumerate(T.TERMS):
        lo_z, hi_z = z[k] - 1.96 * sd[k], z[k] + 1.96 * sd[k]
        low, high = float(t.from_z(lo_z)), float(t.from_z(hi_z))
        if not t.log:
            low, high = max(low, t.low) if t.low == 0.0 else low, high
        others = [i for i in range(len(T.TERMS)) if i != k]
        j = others[int(np.argmax(np.abs(corr[k][others])))]
        out.append(Estimate(t.name, t.unit, float(x[k]), low, high, float(sd[k] / t.prior_sd),
                            (T.TERMS[j].name, float(corr[k][j]))))
    return tuple(out)


def score(windows: Sequence[Window], p: RigParameters, timestep_s: float, nthread: int = 2) -> tuple[LogScore, ...]:
    """Each window replayed whole from its start and scored."""
    if not windows:
        return ()
    pred = replay.simulate(windows, [p], timestep_s, nthread)[0]
    return tuple(LogScore.of(w.log, slice(w.start, w.stop), q) for w, q in zip(windows, pred))


def _screen(problem: Problem, seeds: Sequence[tuple[str, np.ndarray]], options: Options, counter: list[int],
            report: Progress) -> tuple[list[Start], list[tuple[float, np.ndarray]]]:
    """The screening stage: each start's cost, then successive halving (every start gets
    screen_nfev evaluations, then the better half as many again from where it got to, until one is
    left: the regression's points start 3-4 orders of magnitude above the optimum on the shared
    rig, and which of them drops first after a few evaluations decides the basin).  Returns the
    starts and each one's (cost, fitted coordinates) where it got to."""
    starts: list[Start] = []
    screened: list[tuple[float, np.ndarray]] = []
    for origin, z0 in seeds:
        c0 = problem.cost(z0)
        counter[0] += 1
        starts.append(Start(origin, c0, c0, tuple(float(a) for a in T.from_z(z0))))
        screened.append((c0, z0))
    alive = list(range(len(seeds)))
    while options.screen_nfev and alive:
        for k in alive:
            so_far = min(s.cost for s in starts)

            def screening(n: int, c: float, best: float = so_far) -> None:
                report("screening", n, min(c, best))

            sol = problem.solve(screened[k][1], options.screen_nfev, counter, screening)
            screened[k] = (float(sol.cost), sol.x)
            starts[k] = dataclasses.replace(starts[k], cost=float(sol.cost), x=tuple(float(a) for a in T.from_z(sol.x)))
            report("screening", counter[0], min(s.cost for s in starts))
        if len(alive) == 1:
            break
        alive = sorted(alive, key=lambda k: screened[k][0])[:max(1, len(alive) // 2)]
    return starts, screened


def identify(train: Sequence[Window], validate: Sequence[Window] = (), prior: T.Prior | None = None,
             options: Options = DEFAULTS, progress: Progress | None = None) -> Identification:
    """Identify the twin's terms from the training windows, from the generic prior alone (see the
    module docstring); score the training and validation windows whole.

    Args:
        train: the windows fitted; validate: windows only scored.
        prior: the generic prior (default: centred on the handbook MJCF's values).
        progress: called with (stage, evaluations so far, best cost so far) as the fit goes.

    Raises:
        InputError: no training window (field "train").
    """
    if not train:
        raise InputError("train", "one or more windows with free motion", "none")
    prior = prior or handbook_prior()
    report = progress or (lambda stage, n, c: None)
    stage_s: dict[str, float] = {}
    t0 = time.perf_counter()
    reg = global_stage(train, prior, options, report)
    stage_s["regression"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    problem = Problem.of(train, prior, options)
    counter = [0]
    seeds = [(f"regression n={g.exponent:.3g} n_d={g.drag_exponent:.3g} tau={g.lag_s:.3g} s", T.to_z(np.asarray(g.x)))
             for g in starting_points(reg, options.starts)]
    starts, screened = _screen(problem, seeds, options, counter, report)
    stage_s["screening"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    best = int(np.argmin([c for c, _ in screened]))
    # empirical Bayes: the error model's scale set to the misfit the best start reached (a rig the
    # model class misses by 30 % must not outweigh the prior as if it were missed by 5 %)
    # (the scale from the replay errors without the start states: with them, the held-out runs scored
    # alike (the split 60.9 against 59.7 %, leave-one-out 35.4 against 36.9 %) and the closed-loop
    # bands held 38 % of the samples against 55 %)
    problem = problem.scaled(problem.error_scale(screened[best][1])).with_start_states(screened[best][1])
    sol = problem.solve(screened[best][1], options.max_nfev, counter, lambda n, c: report("refinement", n, c))
    sol = _scale_moves(problem, sol, options, counter, lambda n, c: report("refinement", n, c))
    starts[best] = dataclasses.replace(starts[best], cost=float(sol.cost), x=tuple(float(a) for a in T.from_z(sol.x)))
    stage_s["refinement"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    report("scores", counter[0], float(sol.cost))
    est = estimates(sol.x, sol.jac, sol.fun, prior, problem.n_data())
    p = T.from_vector(T.from_z(sol.x), prior.base)
    posterior = calibrated(bands.Posterior(T.NAMES, posterior_covariance(sol.jac, sol.fun, problem.n_data())),
                           train, p, prior, options)
    result = Identification(p, "twin", options.timestep_s, est, tuple(train), tuple(validate),
                            score(train, p, options.timestep_s, options.nthread),
                            score(validate, p, options.timestep_s, options.nthread), float(sol.cost), counter[0],
                            tuple(starts), reg, stage_s,
                            unpinned=identifiability.unpinned(sol.jac, problem.n_data(), [t.name for t in T.TERMS]),
                            posterior=posterior)
    stage_s["scores"] = time.perf_counter() - t0
    return result
