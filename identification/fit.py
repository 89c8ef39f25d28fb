"""Joint nonlinear least squares over logs (paper eq. 19), trust-region reflective.

The residual stacks, for every log and free axis over its fit window, the angle error
[rad] and the rate error weighted by RATE_WEIGHT_S [s].  The Jacobian comes from forward
differences evaluated as one batch of simulations.  The result reports each parameter
with a 95 % interval from the Jacobian, the correlations, whether it sits on a bound, and
whether the logs identify it; an unconverged fit raises FitError.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares

from quad3dof.identification import model as im
from quad3dof.identification.logs import Log
from quad3dof.twin.gamma import Gamma
from quad3dof.twin.model import AXES
from quad3dof.twin.units import rpm_to_rad_s

RATE_WEIGHT_S = 0.1  # rate residuals [rad/s] are worth 0.1 s of angle [rad]

# which Gamma entries a set of free axes can inform (Table 9's scenarios)
INFORMED = {
    "roll": ("G3",), "pitch": ("G8",), "yaw": ("G11",),
    ("roll", "pitch"): ("G1", "G5", "G7", "G9"),
    ("roll", "pitch", "yaw"): ("G2", "G4", "G6", "G10"),
}
EXTRA_AXES = {"k_roll": "roll", "k_pitch": "pitch", "c_roll": "roll", "c_pitch": "pitch", "c_yaw": "yaw",
              "f_roll": "roll", "f_pitch": "pitch", "f_yaw": "yaw", "tau_motor": None}


INPUT_GAIN = {"roll": "G3", "pitch": "G8", "yaw": "G11"}
INIT_ROWS = 15  # rows of a single-axis log used for the initial input-gain estimate


def initial_input_gains(logs: list[Log], c: im.Constants) -> dict[str, float]:
    """Initial G3, G8, G11 from single-axis logs: the early angular acceleration (a quadratic
    fit over the first INIT_ROWS rows of the window) over the torque of the commands.

    A start near the data keeps the first replays from running into gimbal lock, where the
    residual is flat and the optimizer cannot move.
    """
    est: dict[str, list[float]] = {}
    for lg in logs:
        if len(lg.free) != 1 or lg.omega_rpm is None:
            continue
        axis = lg.free[0]
        j = AXES.index(axis)
        a, b = lg.window
        n = min(INIT_ROWS, b - a)
        if n < 5:
            continue
        t = lg.t_s[a:a + n] - lg.t_s[a]
        acc = 2.0 * np.polyfit(t, lg.attitude[a:a + n, j], 2)[0]
        w2 = rpm_to_rad_s(lg.omega_rpm[a]) ** 2
        torque = {"roll": c.b * c.d_cg * (w2[1] - w2[3]), "pitch": c.b * c.d_cg * (w2[0] - w2[2]),
                  "yaw": c.d * (w2[0] - w2[1] + w2[2] - w2[3])}[axis]
        if abs(torque) > 0 and acc / torque > 0:
            est.setdefault(INPUT_GAIN[axis], []).append(acc / torque)
    return {k: float(np.median(v)) for k, v in est.items()}


class FitError(RuntimeError):
    """The fit did not converge, or nothing is identifiable."""


MIN_WINDOW_ROWS = 10


def unusable_reason(log: Log) -> str | None:
    """Why a log cannot be fitted (None when it can)."""
    if log.omega_rpm is None:
        return "no rotor commands"
    n = log.window[1] - log.window[0]
    if n < MIN_WINDOW_ROWS:
        return (f"its fit window holds {n} rows of free motion, fewer than {MIN_WINDOW_ROWS} (it rests on or "
                "bounces off a stop)")
    return None


def usable(logs: list[Log]) -> list[Log]:
    """Logs whose fit window holds free motion (at least MIN_WINDOW_ROWS rows between the stops)."""
    ok = [lg for lg in logs if lg.window[1] - lg.window[0] >= MIN_WINDOW_ROWS]
    if not ok:
        raise FitError("no log has free motion to fit (every window is shorter than "
                       f"{MIN_WINDOW_ROWS} rows: resting on or bouncing off a stop)")
    return ok


def parameters_for(logs: list[Log], extras: tuple[str, ...]) -> tuple[str, ...]:
    """The parameters the logs can inform: Gamma entries by free axes, extras of free axes."""
    names: list[str] = []
    free_sets = {lg.free for lg in logs}
    # a set's order follows the string hashes, which change from run to run: sort fully, or
    # the parameter order (and with it the optimizer's rounding) differs between runs
    for fs in sorted(free_sets, key=lambda fs: (len(fs), [AXES.index(a) for a in fs])):
        for a in fs:
            names += INFORMED[a]
        if {"roll", "pitch"} <= set(fs):
            names += INFORMED[("roll", "pitch")]
        if len(fs) == 3:
            names += INFORMED[("roll", "pitch", "yaw")]
    freed = set().union(*free_sets)
    for group in extras:
        for n in im.EXTRA_GROUPS[group]:
            if EXTRA_AXES[n] is None or EXTRA_AXES[n] in freed:
                names.append(n)
    seen = []
    for n in names:
        if n not in seen:
            seen.append(n)
    return tuple(seen)


def bounds_for(name: str, x0: float) -> tuple[float, float]:
    """Search bounds: inverse inertias within x0/20..x0*20, small coefficients +-(10|x0| + 1)."""
    if name in ("G3", "G8", "G11"):
        return x0 / 20.0, x0 * 20.0
    if name == "tau_motor":
        return 0.0, 0.5
    if name.startswith(("c_", "f_")):
        return 0.0, 50.0
    if name.startswith("k_"):
        return -50.0, 50.0
    span = 10.0 * abs(x0) + 1.0
    return x0 - span, x0 + span


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One fitted parameter."""

    name: str
    value: float
    ci95: float
    unit: str
    at_bound: bool
    identifiable: bool
    initial: float
    reason: str = ""  # why it is not identifiable on its own ("" when it is)


@dataclasses.dataclass(frozen=True)
class FitResult:
    """Attributes:
        parameters: the fitted ones.
        fixed: every other model value (the Gamma not informed, extras off, b, d, d_cg).
        correlation: (P, P) correlation matrix of the estimates.
        per_log: for each log, per free axis: NRMSE fit [%] and RMSE [deg] of the angle.
        cost: final 0.5 * sum(residual^2).
        nfev: residual evaluations; njev: Jacobian evaluations.
        message: the optimizer's message.
        b_fixed: the thrust factor held fixed [N s^2/rad^2] and where it came from.
    """

    parameters: tuple[Parameter, ...]
    fixed: dict
    correlation: np.ndarray
    per_log: list[LogScore]
    cost: float
    nfev: int
    njev: int
    message: str
    b_fixed: tuple[float, str]
    skipped: tuple[tuple[str, str], ...] = ()  # (log, why) of the logs left out

    def values(self) -> dict[str, float]:
        """Every model value, fitted ones included."""
        out = dict(self.fixed)
        out.update({p.name: p.value for p in self.parameters})
        return out


def _residuals(batch: im.Batch, traj: np.ndarray) -> np.ndarray:
    """(B, M) residuals for trajectories (B, L, N, 6)."""
    parts = []
    for i, lg in enumerate(batch.logs):
        a, b = lg.window
        n = b - a
        for j, axis in enumerate(AXES):
            if axis not in lg.free:
                continue
            parts.append(traj[:, i, 1:n, j] - lg.attitude[a + 1:b, j])
            parts.append(RATE_WEIGHT_S * (traj[:, i, 1:n, 3 + j] - lg.rates[a + 1:b, j]))
    return np.concatenate(parts, axis=1)


@dataclasses.dataclass(frozen=True)
class Targets:
    """`_residuals` as one gather: for a batch, the flat (L, N, 6) indices of the simulated
    values the residual compares, the measured values and the weights (1 for angles,
    RATE_WEIGHT_S for rates), in `_residuals`' order; the same numbers, without a Python
    loop over logs and axes per evaluation."""

    index: np.ndarray
    measured: np.ndarray
    weight: np.ndarray
    log_of: np.ndarray  # the log of each residual

    @classmethod
    def of(cls, batch: im.Batch) -> Targets:
        nmax = batch.omega_rad_s.shape[1]
        index, measured, weight, log_of = [], [], [], []
        for i, lg in enumerate(batch.logs):
            a, b = lg.window
            rows = np.arange(1, b - a)
            for j, axis in enumerate(AXES):
                if axis not in lg.free:
                    continue
                for col, data, w in ((j, lg.attitude[a + 1:b, j], 1.0), (3 + j, lg.rates[a + 1:b, j], RATE_WEIGHT_S)):
                    index.append((i * nmax + rows) * 6 + col)
                    measured.append(data)
                    weight.append(np.full(len(rows), w))
                    log_of.append(np.full(len(rows), i))
        return cls(np.concatenate(index), np.concatenate(measured), np.concatenate(weight), np.concatenate(log_of))

    def residuals(self, traj: np.ndarray) -> np.ndarray:
        """(B, M) residuals for trajectories (B, L, N, 6), NaN replaced by 10 (as the fit does)."""
        res = (traj.reshape(len(traj), -1)[:, self.index] - self.measured) * self.weight
        return np.nan_to_num(res, nan=10.0, copy=False)


def nrmse_fit(measured: np.ndarray, model: np.ndarray) -> float:
    """The "compare" fit of system identification: 100 (1 - |y - y_hat| / |y - mean(y)|) [%]."""
    den = np.linalg.norm(measured - measured.mean())
    return float(100.0 * (1.0 - np.linalg.norm(measured - model) / den)) if den > 0 else float("nan")


@dataclasses.dataclass(frozen=True)
class LogScore:
    """How a model's angles match a log over a row range, per free axis.

    Attributes:
        path: the log.
        window_s: first and last time of the range [s].
        fit_percent: NRMSE fit, 100 (1 - |y - y_hat| / |y - mean(y)|) [%].
        rmse_deg: RMSE of the angle [deg].
        peak_deg: largest |error| of the angle [deg].
        travel_deg: how far the logged angle moves over the range, max - min [deg].
    """

    path: str
    window_s: tuple[float, float]
    fit_percent: dict[str, float]
    rmse_deg: dict[str, float]
    peak_deg: dict[str, float]
    travel_deg: dict[str, float] = dataclasses.field(default_factory=dict)

    @classmethod
    def of(cls, log: Log, rows: slice | np.ndarray, predicted: np.ndarray) -> LogScore:
        """The score of predicted angles (n, >= 3) [rad] against the log's rows (a slice or mask)."""
        y_all = log.attitude[rows]
        t = log.t_s[rows]
        fit, rmse, peak, travel = {}, {}, {}, {}
        for j, axis in enumerate(AXES):
            if axis in log.free and len(y_all):
                y, e = y_all[:, j], y_all[:, j] - predicted[:, j]
                fit[axis] = nrmse_fit(y, predicted[:, j])
                rmse[axis] = float(np.degrees(np.sqrt(np.mean(e**2))))
                peak[axis] = float(np.degrees(np.max(np.abs(e))))
                travel[axis] = float(np.degrees(np.ptp(y)))
        window = (float(t[0]), float(t[-1])) if len(t) else (math.nan, math.nan)
        return cls(log.source, window, fit, rmse, peak, travel)


def per_log_fit(batch: im.Batch, traj: np.ndarray) -> list[LogScore]:
    """The score of one trajectory (L, N, 6) over each log's window."""
    return [LogScore.of(lg, slice(*lg.window), traj[i, :lg.window[1] - lg.window[0]])
            for i, lg in enumerate(batch.logs)]


def split(logs: list[Log], horizon_s: float | None) -> list[Log]:
    """Each log's window cut into pieces of horizon_s, each started from the measured state
    (multiple shooting: an open-loop unstable rig cannot be fitted over long replays)."""
    if horizon_s is None:
        return logs
    out = []
    for lg in logs:
        a, b = lg.window
        n = max(MIN_WINDOW_ROWS, int(round(horizon_s / lg.sample_time_s)))
        for s in range(a, b, n):
            e = min(b, s + n)
            if e - s >= max(3, n // 2):
                out.append(dataclasses.replace(lg, window=(s, e)))
    return out


def identify(logs: list[Log], gamma0: Gamma, extras: tuple[str, ...] = (), constants: im.Constants = im.Constants(),
             names: tuple[str, ...] | None = None, initial: dict[str, float] | None = None,
             b_source: str = "paper Table 1", max_nfev: int = 200, horizon_s: float | None = None) -> FitResult:
    """Fit in stages: the single-axis logs first (their input gains, pendulum and friction),
    then every log from there (a far-off start makes multi-axis replays diverge).

    With horizon_s, the residual is the horizon_s-ahead prediction error from the measured
    state (the windows split by `split`); per-log fits are still reported over the whole
    window.  Other arguments as `identify_once`.
    """
    skipped = tuple((lg.source, why) for lg in logs if (why := unusable_reason(lg)) is not None)
    logs = [lg for lg in logs if unusable_reason(lg) is None]
    if skipped and not logs:
        raise FitError("no log can be fitted: " + "; ".join(f"{p}: {w}" for p, w in skipped))
    if skipped:
        return dataclasses.replace(identify(logs, gamma0, extras, constants, names, initial, b_source, max_nfev,
                                            horizon_s), skipped=skipped)
    if horizon_s is not None:
        whole = logs
        res = identify(split(logs, horizon_s), gamma0, extras, constants, names, initial, b_source, max_nfev)
        batch = im.Batch.pack(whole)
        vals = res.values()
        params = {k: np.array([v]) for k, v in vals.items() if k not in ("b", "d", "d_cg")}
        best = im.simulate(batch, params, constants, window_only=True)[0]
        return dataclasses.replace(res, per_log=per_log_fit(batch, best))
    single = [lg for lg in logs if len(lg.free) == 1]
    if names is None and single and len(single) < len(logs):
        first = identify_once(single, gamma0, extras, constants, None, initial, b_source, max_nfev)
        vals = first.values()
        gamma1 = im.gamma_of(vals)
        init = {k: v for k, v in vals.items() if k not in gamma1.as_dict() and k not in ("b", "d", "d_cg")}
        return identify_once(logs, gamma1, extras, constants, None, init, b_source, max_nfev)
    return identify_once(logs, gamma0, extras, constants, names, initial, b_source, max_nfev)


def identify_once(logs: list[Log], gamma0: Gamma, extras: tuple[str, ...] = (),
                  constants: im.Constants = im.Constants(), names: tuple[str, ...] | None = None,
                  initial: dict[str, float] | None = None, b_source: str = "paper Table 1",
                  max_nfev: int = 200) -> FitResult:
    """Fit the Gamma model (and extras) to logs jointly with least_squares(method='trf').

    Args:
        logs: logs with rotor commands and fit windows.
        gamma0: initial Gamma (also the value of every Gamma entry not fitted).
        extras: groups of im.EXTRA_GROUPS to switch on.
        constants: b, d, d_cg held fixed.
        names: parameters to fit (default: what the logs inform, `parameters_for`).
        initial: initial values of extras (default 0, tau_motor 0.02 s).
        b_source: where the fixed b comes from (reported).
        max_nfev: iteration budget.

    Raises:
        FitError: no rotor commands, nothing to fit, or no convergence.
    """
    for lg in logs:
        if lg.omega_rpm is None:
            raise FitError(f"{lg.source}: the log has no rotor commands; it cannot be used for identification")
    names = names or parameters_for(logs, extras)
    if not names:
        raise FitError("nothing to fit: the logs inform no parameter")
    values = im.default_values(gamma0)
    values.update({"tau_motor": 0.02 if "motor" in extras else 0.0})
    for g in extras:
        for n in im.EXTRA_GROUPS[g]:
            if n.startswith(("c_", "f_")):
                values[n] = 0.1
    values.update({k: v for k, v in (initial or {}).items()
                   if not (k in names and k.startswith(("c_", "f_", "tau")) and v == 0)})
    if initial is None or not any(k in initial for k in INPUT_GAIN.values()):
        for gain, v in initial_input_gains(logs, constants).items():
            if gain in names:
                values[gain] = v
    batch = im.Batch.pack(logs)
    x0 = np.array([values[n] for n in names])
    bounds = np.array([bounds_for(n, v if v != 0 else 1.0) if n in ("G3", "G8", "G11") else bounds_for(n, v)
                       for n, v in zip(names, x0)])
    x0 = np.clip(x0, bounds[:, 0], bounds[:, 1])
    scale = np.maximum(np.abs(x0), 1e-3)

    def params(xs: np.ndarray) -> dict[str, np.ndarray]:
        out = {k: np.full(len(xs), v) for k, v in values.items()}
        for j, n in enumerate(names):
            out[n] = xs[:, j]
        return out

    targets = Targets.of(batch)

    # which logs each parameter's perturbation can move: the others' Jacobian entries are 0
    # without simulating them (their perturbed replay is the unperturbed one, bit for bit)
    acts = np.array([[im.acts_on(n, lg.free) for lg in batch.logs] for n in names])
    still = ~acts[:, targets.log_of]

    def residuals(xs: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        return targets.residuals(im.simulate(batch, params(xs), constants, window_only=True, active=active))

    tau_at = names.index("tau_motor") if "tau_motor" in names else None
    last: dict[str, np.ndarray] = {}

    def fun(x):
        f = residuals(x[None])[0]
        last["x"], last["f"] = x.copy(), f
        return f

    def jac(x):
        h = 1e-6 * scale
        xs = np.vstack([x[None], x[None] + np.diag(h)])
        xs[1:] = np.minimum(xs[1:], bounds[:, 1])
        steps = xs[1:].diagonal() - x
        flip = steps == 0
        if np.any(flip):  # at the upper bound: step down instead
            xs[1:][flip, np.flatnonzero(flip)] = x[flip] - h[flip]
            steps = xs[1:].diagonal() - x
        # the optimizer asks for the Jacobian where it last evaluated the residual: reuse it
        # (the same numbers, unless the batch's perturbed motor lag switches the lag on for x)
        same_lag = tau_at is None or (x[tau_at] > 0) == bool(np.any(xs[:, tau_at] > 0))
        if same_lag and "x" in last and np.array_equal(last["x"], x):
            base, moved = last["f"], residuals(xs[1:], acts)
        else:
            res = residuals(xs, np.vstack([np.ones((1, len(batch.logs)), dtype=bool), acts]))
            base, moved = res[0], res[1:]
        moved = np.where(still, base, moved)
        return ((moved - base) / steps[:, None]).T

    sol = least_squares(fun, x0, jac=jac, bounds=(bounds[:, 0], bounds[:, 1]), method="trf", x_scale=scale,
                        max_nfev=max_nfev)
    if sol.status <= 0 or not np.all(np.isfinite(sol.x)):
        raise FitError(f"the fit did not converge after {sol.nfev} evaluations: {sol.message}")
    j = sol.jac
    m, p = j.shape
    dof = max(1, m - p)
    sigma2 = 2.0 * sol.cost / dof
    jtj = j.T @ j
    try:
        cov = sigma2 * np.linalg.pinv(jtj, rcond=1e-12)
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.inf)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    corr = np.nan_to_num(corr)
    s = np.linalg.svd(j * scale, compute_uv=False)
    rank_ok = s[-1] > 1e-8 * s[0] if len(s) else False
    params_out = []
    for k, n in enumerate(names):
        tol = 1e-6 * (bounds[k, 1] - bounds[k, 0])
        at_bound = bool(sol.x[k] - bounds[k, 0] < tol or bounds[k, 1] - sol.x[k] < tol)
        ci = 1.96 * sd[k]
        others = np.abs(np.delete(corr[k], k)) if p > 1 else np.zeros(0)
        reasons = []
        if not rank_ok:
            reasons.append("the Jacobian is rank deficient (some combination of parameters does not change the fit)")
        if at_bound:
            reasons.append(f"it sits on a bound [{bounds[k, 0]:.6g}, {bounds[k, 1]:.6g}]")
        if not (np.isfinite(ci) and ci < 0.5 * max(abs(sol.x[k]), 1e-12)):
            reasons.append(f"its 95 % interval +-{ci:.3g} is wider than half its value")
        if others.size and others.max() >= 0.99:
            j_other = [n2 for k2, n2 in enumerate(names) if k2 != k][int(np.argmax(others))]
            reasons.append(f"it correlates at {others.max():.3f} with {j_other}")
        params_out.append(Parameter(n, float(sol.x[k]), float(ci), im.UNITS[n], at_bound, not reasons, float(x0[k]),
                                    "; ".join(reasons)))
    best = im.simulate(batch, params(sol.x[None]), constants, window_only=True)[0]
    fixed = {k: float(v) for k, v in values.items() if k not in names}
    fixed.update(b=constants.b, d=constants.d, d_cg=constants.d_cg)
    return FitResult(parameters=tuple(params_out), fixed=fixed, correlation=corr, per_log=per_log_fit(batch, best),
                     cost=float(sol.cost), nfev=int(sol.nfev), njev=int(sol.njev or 0), message=str(sol.message),
                     b_fixed=(constants.b, b_source))


def to_document(result: FitResult, logs: list[Log], extras: tuple[str, ...],
                skipped: Sequence[tuple[str, str]] = ()) -> dict:
    """The result file as a TOML document: the fit, every model value, the fitted parameters
    with intervals, units and why any is not identifiable, the fit per log and the logs left out."""
    return {"fit": {"method": "scipy.optimize.least_squares, trf", "cost": result.cost, "nfev": result.nfev,
                    "message": result.message, "b_fixed": result.b_fixed[0], "b_source": result.b_fixed[1],
                    "extras": list(extras), "logs": [lg.source for lg in logs]},
            "values": result.values(),
            "parameters": {p.name: {"value": p.value, "ci95": p.ci95, "unit": p.unit, "at_bound": p.at_bound,
                                    "identifiable": p.identifiable, "reason": p.reason, "initial": p.initial}
                           for p in result.parameters},
            "per_log": [dataclasses.asdict(e) for e in result.per_log],
            "skipped": [{"path": path, "reason": why} for path, why in skipped]}
