"""The global stage: an equation-error regression of the twin's terms on MuJoCo's inverse dynamics.

Along each window the measured attitude, its Euler rates (smoothed) and their derivative give
the generalized force the gimbal needed, M(q) q'' + c(q, q'), which `mujoco.mj_inverse`
computes on the twin itself.  That force is affine in the inertial terms (the inertia about the
pivot, the rotor inertia, the CG vector, the pitch ring's CG: a column each, by perturbing the
MjSpec) and must equal the rotors' generalized force, linear in each rotor's thrust at W0 and
in its yaw drag (through MuJoCo's site Jacobians), plus Coulomb and viscous friction.  For a
given thrust exponent n and motor lag tau that is a linear least-squares problem; with the
generic prior as extra rows it always has one solution.  A grid over (n, tau) makes the search
global in the two terms that enter nonlinearly, and needs no start value at all: this is what
the output-error fit (`identification.fit`) starts from.

Per-rotor yaw drag enters as one coefficient per rotor (its drag torque at W0), on a drag curve of
exponent 2 or of the thrust's (`DRAG_EXPONENT`); the start takes each spin direction's arm as the
ratio of the summed coefficients to the summed thrusts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from scipy.optimize import minimize
from scipy.signal import lfilter, savgol_filter

from quad3dof.identification import replay, terms as T
from quad3dof.identification.windows import Window
from quad3dof.twin import kinematics, model, rotors
from quad3dof.twin.calibration import CCW_ROTORS, RigParameters
from quad3dof.core.errors import InputError
from quad3dof.twin.units import RAD_S_PER_RPM
from quad3dof.twin.variants import AXES

#: the grid of the nonlinear terms (the best three points are then refined continuously, `_Equations.refine`)
EXPONENT_GRID = tuple(np.round(np.arange(1.6, 3.61, 0.2), 2))
#: the drag exponents tried at each thrust exponent n: 2 (drag on the rotor speed squared, the speed
#: regulated to the command) and n (drag with the thrust: the ESC maps the command to the speed)
DRAG_EXPONENT = 2.0
LAG_GRID_S = (0.0, 0.01, 0.02, 0.03, 0.045, 0.065, 0.09, 0.12, 0.15)
#: Savitzky-Golay smoothing of the Euler rates before they are differentiated [s]
SMOOTH_S = 0.12
#: Coulomb friction's sign is smoothed over this rate [rad/s]
SIGN_RATE = math.radians(2.0)
#: the inertial terms, perturbed on the MjSpec one at a time (each column of the regressor)
INERTIAL = ("inertia_xx", "inertia_zz", "inertia_xz", "rotor_inertia", "cg_x", "cg_y", "cg_z", "pitch_ring_cg_z")
#: perturbation of each inertial term (the force is affine in it, so the step only needs to be
#: large against round-off) [its unit]
PERTURBATION = {"inertia_xx": 1e-3, "inertia_zz": 1e-3, "inertia_xz": 1e-3, "rotor_inertia": 1e-5, "cg_x": 1e-3,
                "cg_y": 1e-3, "cg_z": 1e-3, "pitch_ring_cg_z": 1e-2}
FRICTION = ("friction_roll", "friction_pitch", "friction_yaw", "damping_roll", "damping_pitch", "damping_yaw")


@dataclasses.dataclass(frozen=True)
class Rows:
    """The measured motion along the windows, row by row (n rows over all windows).

    Attributes:
        window: the window index of each row (n,); axis_free: (n, 3) the row's free axes.
        q, dq, ddq: Euler angles, rates and accelerations (n, 3) [rad, rad/s, rad/s^2].
        spans: each window's (start, stop) rows in its log; dt: each window's row spacing [s].
        deriv: each window's Savitzky-Golay derivative as a (m, m) matrix over its rows (`smooth`).
    """

    window: np.ndarray
    axis_free: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    spans: tuple[tuple[int, int], ...]
    dt: tuple[float, ...]
    deriv: tuple[np.ndarray, ...]

    def filtered(self, values: np.ndarray, integral: bool = False) -> np.ndarray:
        """`smooth` applied window by window to a (n, ...) regressor (integral: values is its
        running integral already)."""
        out = np.empty_like(values)
        for k, (dt, d) in enumerate(zip(self.dt, self.deriv)):
            sel = self.window == k
            v = values[sel]
            if not integral:
                v = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, axis=0)])
            out[sel] = (d @ v.reshape(len(v), -1)).reshape(v.shape)
        return out


def _kernel_rows(dt_s: float, n_rows: int) -> int:
    n = max(5, int(round(SMOOTH_S / dt_s)) | 1)
    return min(n, n_rows - (1 - n_rows % 2))


def derivative_matrix(n_rows: int, dt_s: float) -> np.ndarray:
    """The Savitzky-Golay derivative (quadratic over SMOOTH_S, `mode="interp"` at the edges) over n
    rows as a matrix: the filter the accelerations get.  Every other term of the equation gets the
    same derivative of its own running integral (`Rows.filtered`), so both sides see one filter."""
    n = _kernel_rows(dt_s, n_rows)
    if n < 3:
        return np.asarray(np.gradient(np.eye(n_rows), dt_s, axis=0))
    return np.asarray(savgol_filter(np.eye(n_rows), n, 2, deriv=1, delta=dt_s, axis=0, mode="interp"))


def _rows(windows: Sequence[Window]) -> Rows:
    idx, free, q, dq, ddq, spans, mats = [], [], [], [], [], [], []
    for k, w in enumerate(windows):
        lg = w.log
        rates = lg.rates if lg.rate_kind == "euler_rates" else kinematics.euler_rates_rows(lg.attitude, lg.rates)
        sl = slice(w.start, w.stop)
        m = w.stop - w.start
        d = derivative_matrix(m, lg.sample_time_s)
        idx.append(np.full(m, k))
        free.append(np.tile(w.free_mask, (m, 1)))
        q.append(lg.attitude[sl])
        dq.append(np.where(w.free_mask, rates[sl], 0.0))
        ddq.append(np.where(w.free_mask, d @ rates[sl], 0.0))
        spans.append((w.start, w.stop))
        mats.append(d)
    return Rows(np.concatenate(idx), np.vstack(free), np.vstack(q), np.vstack(dq), np.vstack(ddq), tuple(spans),
                tuple(w.log.sample_time_s for w in windows), tuple(mats))


def _speeds(w: Window, tau: float, timestep_s: float) -> tuple[np.ndarray, int, int]:
    """Each rotor's lagged speed at the start of every physics step from motors-on to the log's end
    (steps, 4) [rad/s] (`twin.rotors`, `identification.replay.start_speeds`), the first row and the
    steps per row."""
    lg = w.log
    if lg.omega_rpm is None:
        raise InputError(lg.source, "rotor commands for the regression", "a log without them")
    cmd = lg.omega_rpm * RAD_S_PER_RPM
    first = int(np.searchsorted(lg.t_s, lg.motors_on_s - 1e-9))
    at_rest = lg.motors_on_s > lg.t_s[0] + 1e-6
    k = replay.steps_per_row(lg.sample_time_s, timestep_s)
    if first >= len(cmd):
        return np.zeros((0, 4)), first, k
    held = np.repeat(cmd[first:], k, axis=0)  # each step's command
    keep = rotors.keep_factor(tau, timestep_s)
    s0 = np.zeros(4) if at_rest else cmd[first]
    if keep == 0.0:
        return held, first, k
    # s[j+1] = keep s[j] + (1 - keep) W[j]
    nxt = lfilter([1.0 - keep], [1.0, -keep], held, axis=0, zi=(keep * s0)[None])[0]
    return np.vstack([s0[None], nxt[:-1]]), first, k


def _curve_integral(w: Window, steps: np.ndarray, first: int, k: int, exponent: float, w0: float,
                    timestep_s: float) -> np.ndarray:
    """Over the window's rows: the running integral of each rotor's curve (Omega / W0)^exponent of
    its lagged speed [s], summed over each row's physics steps as the replay applies it (m, 4)."""
    n = len(w.log.t_s)
    integral = np.zeros((n, 4))
    if len(steps):
        per_row = ((steps / w0) ** exponent * timestep_s).reshape(n - first, k, 4).sum(axis=1)
        integral[first:] = np.concatenate([np.zeros((1, 4)), np.cumsum(per_row, axis=0)])[:-1]
    return integral[w.start:w.stop]


class _Inverse:
    """MuJoCo's inverse dynamics of a rig over the rows: the generalized force at the gimbal dofs
    (n, 3), in roll, pitch, yaw order, friction and the joint limits off."""

    def __init__(self, windows: Sequence[Window], rows: Rows):
        self.windows = windows
        self.rows = rows
        #: the rotor curves' reference speed W0 of the MJCF [rad/s] (set by rotor_columns)
        self.ref_speed_rad_s = float("nan")

    def force(self, p: RigParameters, speed: np.ndarray | None = None, dspeed: np.ndarray | None = None
              ) -> np.ndarray:
        """M(q) q'' (the filtered acceleration) plus the filtered velocity and gravity forces c(q, q')."""
        inertial, bias = self._forces(p, speed, dspeed)
        return inertial + self.rows.filtered(bias)

    def _forces(self, p: RigParameters, speed: np.ndarray | None, dspeed: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray]:
        """(M(q) q'', c(q, q')) at every row, each (n, 3): mj_inverse with q'' and without it."""
        p = dataclasses.replace(p, friction_nm=(0.0, 0.0, 0.0), damping_nms=(0.0, 0.0, 0.0),
                                body_damping_nms=(0.0, 0.0, 0.0))
        inertial, bias = np.zeros((len(self.rows.q), 3)), np.zeros((len(self.rows.q), 3))
        models: dict[tuple[str, ...], tuple[mujoco.MjModel, mujoco.MjData, model.Rig]] = {}
        for k, w in enumerate(self.windows):
            if w.log.free not in models:
                spec, _, axes = model.build_spec("handbook", free=w.log.free, parameters=p)
                for a in axes:
                    spec.joint(a).limited = mujoco.mjtLimited.mjLIMITED_FALSE
                m = spec.compile()
                models[w.log.free] = (m, mujoco.MjData(m), model.rig_from_model(m, "inverse", axes))
            m, d, rig = models[w.log.free]
            m = _weld(m, rig, w.attitude0)
            dofs = [(j, rig.dof_adr[j]) for j in range(3) if rig.dof_adr[j] >= 0]
            sel = np.flatnonzero(self.rows.window == k)
            for r in sel:
                d.qpos[:] = 0.0
                d.qvel[:] = 0.0
                d.qacc[:] = 0.0
                for j in range(3):
                    if rig.qpos_adr[j] >= 0:
                        d.qpos[rig.qpos_adr[j]] = self.rows.q[r, j]
                        d.qvel[rig.dof_adr[j]] = self.rows.dq[r, j]
                        d.qacc[rig.dof_adr[j]] = self.rows.ddq[r, j]
                if speed is not None and dspeed is not None:
                    for i in range(4):
                        d.qvel[rig.rotor_dof_adr[i]] = speed[r, i]
                        d.qacc[rig.rotor_dof_adr[i]] = dspeed[r, i]
                mujoco.mj_inverse(m, d)
                full = d.qfrc_inverse.copy()
                d.qacc[:] = 0.0
                mujoco.mj_inverse(m, d)
                for j, adr in dofs:
                    inertial[r, j] = full[adr] - d.qfrc_inverse[adr]
                    bias[r, j] = d.qfrc_inverse[adr]
        return inertial, bias

    def rotor_columns(self, p: RigParameters) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3, 4) generalized force per N of each rotor's thrust, and per N m of its yaw drag."""
        thrust = np.zeros((len(self.rows.q), 3, 4))
        drag = np.zeros_like(thrust)
        models: dict[tuple[str, ...], tuple[mujoco.MjModel, mujoco.MjData, model.Rig]] = {}
        jacp, jacr = np.zeros((3, 0)), np.zeros((3, 0))
        for k, w in enumerate(self.windows):
            if w.log.free not in models:
                spec, _, axes = model.build_spec("handbook", free=w.log.free, parameters=p)
                m = spec.compile()
                models[w.log.free] = (m, mujoco.MjData(m), model.rig_from_model(m, "inverse", axes))
            m, d, rig = models[w.log.free]
            self.ref_speed_rad_s = rig.rotors.ref_speed_rad_s
            m = _weld(m, rig, w.attitude0)
            jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"rotor{i + 1}") for i in range(4)]
            for r in np.flatnonzero(self.rows.window == k):
                d.qpos[:] = 0.0
                for j in range(3):
                    if rig.qpos_adr[j] >= 0:
                        d.qpos[rig.qpos_adr[j]] = self.rows.q[r, j]
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                for i, s in enumerate(sites):
                    mujoco.mj_jacSite(m, d, jacp, jacr, s)
                    rot = d.site_xmat[s].reshape(3, 3)
                    f = jacp.T @ (rot @ np.array([0.0, 0.0, -1.0]))
                    tq = jacr.T @ (rot @ np.array([0.0, 0.0, 1.0]))
                    for j in range(3):
                        if rig.dof_adr[j] >= 0:
                            thrust[r, j, i] = f[rig.dof_adr[j]]
                            drag[r, j, i] = tq[rig.dof_adr[j]]
        return thrust, drag


def _weld(m0: mujoco.MjModel, rig: model.Rig, attitude0: np.ndarray) -> mujoco.MjModel:
    return replay.welded(m0, rig, attitude0)


@dataclasses.dataclass(frozen=True)
class GridPoint:
    """One (exponent, lag) of the grid and the regression's solution there.

    Attributes:
        exponent, lag_s, drag_exponent: the grid point; cost: the equation-error cost;
        x: the terms' values at the solution (TERMS order), physical (clipped into bounds).
    """

    exponent: float
    lag_s: float
    drag_exponent: float
    cost: float
    x: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Regression:
    """The global stage's result: every grid point, best first."""

    points: tuple[GridPoint, ...]
    rows: int
    elapsed_s: float

    @property
    def best(self) -> GridPoint:
        return self.points[0]


class _Equations:
    """The regression's linear system at any (exponent, drag exponent, lag): the parts that do not
    depend on them (MuJoCo's inverse dynamics of the inertial terms, the rotors' site Jacobians,
    the friction columns) computed once; the rotors' spin (gyroscopic) part at the nearest lag of
    LAG_GRID_S (it is small and nearly lag-independent)."""

    def __init__(self, windows: Sequence[Window], prior: T.Prior, timestep_s: float):
        self.timestep_s = timestep_s
        self.windows = list(windows)
        self.prior = prior
        self.rows = rows = _rows(windows)
        self.inv = inv = _Inverse(windows, rows)
        self.x0 = x0 = np.asarray(prior.mean, dtype=float)
        self.p0 = p0 = T.from_vector(x0, prior.base)
        base_force = inv.force(p0)
        self.cols = {}
        for name in INERTIAL:
            if name == "rotor_inertia":
                continue
            x = x0.copy()
            x[T.INDEX[name]] += PERTURBATION[name]
            self.cols[name] = (inv.force(T.from_vector(x, prior.base)) - base_force) / PERTURBATION[name]
        self.thrust_cols, self.drag_cols = inv.rotor_columns(p0)
        self.w0 = inv.ref_speed_rad_s
        # acceleration units: each axis's row divided by the pivot inertia about it, so axes weigh alike
        self.scale = np.array([x0[T.INDEX["inertia_xx"]], prior.base.inertia_kgm2[1], x0[T.INDEX["inertia_zz"]]])
        self.sign_f = rows.filtered(np.tanh(rows.dq / SIGN_RATE))
        self.dq_f = rows.filtered(rows.dq)
        self.mask = rows.axis_free.astype(bool)
        self._spin: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._steps: dict[float, list[tuple[np.ndarray, int, int]]] = {}

    def steps(self, tau: float) -> list[tuple[np.ndarray, int, int]]:
        """`_speeds` of every window at a lag (cached: the exponents share them)."""
        if tau not in self._steps:
            if len(self._steps) > 64:
                self._steps.clear()
            self._steps[tau] = [_speeds(w, tau, self.timestep_s) for w in self.windows]
        return self._steps[tau]

    def spin(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """(the force at the prior with the rotors spinning, the rotor inertia's column) at the grid
        lag nearest tau."""
        key = min(LAG_GRID_S, key=lambda g: abs(g - tau))
        if key not in self._spin:
            speed = np.vstack([st[::k][w.start - first:w.stop - first] if len(st) else np.zeros((w.rows, 4))
                               for w, (st, first, k) in zip(self.windows, self.steps(key))])
            dspeed = self.rows.filtered(speed, integral=True)  # the derivative through the rates' filter
            x_ir = self.x0.copy()
            x_ir[T.INDEX["rotor_inertia"]] += PERTURBATION["rotor_inertia"]
            f_spin0 = self.inv.force(self.p0, speed, dspeed)
            col_ir = (self.inv.force(T.from_vector(x_ir, self.prior.base), speed, dspeed) - f_spin0) \
                / PERTURBATION["rotor_inertia"]
            self._spin[key] = (f_spin0, col_ir)
        return self._spin[key]

    def _rotor_block(self, cols: np.ndarray, tau: float, exponent: float) -> np.ndarray:
        frac = np.vstack([_curve_integral(w, st, first, k, exponent, self.w0, self.timestep_s)
                          for w, (st, first, k) in zip(self.windows, self.steps(tau))])
        # the rotor columns vary slowly (with the attitude): the integral of column x curve is the
        # column at the row times the curve's integral's increments, accumulated
        inc = cols * np.diff(frac, axis=0, prepend=frac[:1])[:, None, :]
        return self.rows.filtered(_cumulate(inc, self.rows), integral=True)

    def solve(self, exponent: float, drag_exponent: float, tau: float) -> GridPoint:
        f_spin0, col_ir = self.spin(tau)
        frac_t = self._rotor_block(self.thrust_cols, tau, exponent)
        frac_d = frac_t if drag_exponent == exponent and np.array_equal(self.thrust_cols, self.drag_cols) \
            else self._rotor_block(self.drag_cols, tau, drag_exponent)
        blocks, unk = [], []
        for nm in INERTIAL:
            blocks.append(col_ir if nm == "rotor_inertia" else self.cols[nm])
            unk.append(nm)
        for i in range(4):
            blocks.append(-frac_t[:, :, i])
            unk.append(f"k{i}")
        for i in range(4):
            blocks.append(-frac_d[:, :, i])
            unk.append(f"c{i}")
        for j in range(3):
            blocks.append(np.where(np.arange(3) == j, self.sign_f, 0.0))
            unk.append(f"friction_{AXES[j]}")
        for j in range(3):
            blocks.append(np.where(np.arange(3) == j, self.dq_f, 0.0))
            unk.append(f"damping_{AXES[j]}")
        a = np.stack(blocks, axis=2)  # (rows, 3, unknowns)
        a_rows = (a / self.scale[None, :, None])[self.mask]
        b_rows = (-f_spin0 / self.scale[None, :])[self.mask]
        sol, cost = _solve(a_rows, b_rows, unk, self.prior, self.x0, self.rows)
        x = _to_terms(sol, unk, self.x0)
        x[T.INDEX["thrust_exponent"]] = exponent
        x[T.INDEX["drag_exponent"]] = drag_exponent
        x[T.INDEX["motor_tau"]] = tau
        x = T.physical(x, self.prior)
        return GridPoint(float(exponent), float(tau), float(drag_exponent), cost, tuple(float(v) for v in x))

    def refine(self, g: GridPoint) -> GridPoint:
        """The grid point's exponent and lag refined continuously (Nelder-Mead on the regression's
        cost, the drag exponent tied to the thrust's or held at 2 as at the grid point)."""
        tied = g.drag_exponent == g.exponent

        lo, hi = T.term("thrust_exponent"), T.term("motor_tau")

        def clip(v) -> tuple[float, float]:
            return float(np.clip(v[0], lo.low, lo.high)), float(np.clip(v[1], hi.low, hi.high))

        def cost(v):
            n, tau = clip(v)
            return self.solve(n, n if tied else g.drag_exponent, tau).cost

        res = minimize(cost, [g.exponent, g.lag_s], method="Nelder-Mead",
                       options={"initial_simplex": [[g.exponent, g.lag_s], [g.exponent + 0.05, g.lag_s],
                                                    [g.exponent, g.lag_s + 0.01]], "xatol": 0.005, "fatol": 1e-7,
                                "maxfev": REFINE_NFEV})
        n, tau = clip(res.x)
        best = self.solve(n, n if tied else g.drag_exponent, tau)
        return best if best.cost < g.cost else g


#: cost evaluations of each refinement
REFINE_NFEV = 40


def regress(windows: Sequence[Window], prior: T.Prior, timestep_s: float, exponents: Sequence[float] = EXPONENT_GRID,
            lags_s: Sequence[float] = LAG_GRID_S, refine: int = 3,
            progress: Callable[[int], None] | None = None) -> Regression:
    """The equation-error regression over the (exponent, lag) grid, each exponent with the drag
    exponent at 2 and at the thrust's, the best `refine` points refined continuously (see the
    module docstring); progress(points solved) as it goes."""
    import time

    t0 = time.perf_counter()
    eq = _Equations(windows, prior, timestep_s)
    points = []
    for tau in lags_s:
        for n in exponents:
            for nd in dict.fromkeys((DRAG_EXPONENT, float(n))):
                points.append(eq.solve(float(n), nd, float(tau)))
                if progress is not None:
                    progress(len(points))
    points.sort(key=lambda g: g.cost)
    refined = [eq.refine(g) for g in points[:refine]]
    points = sorted(refined + points[refine:], key=lambda g: g.cost)
    return Regression(tuple(points), len(eq.rows.q), time.perf_counter() - t0)


def _cumulate(increments: np.ndarray, rows: Rows) -> np.ndarray:
    """Running sums of per-row increments, restarted at each window."""
    out = np.empty_like(increments)
    for k in range(len(rows.dt)):
        sel = np.flatnonzero(rows.window == k)
        inc = increments[sel].copy()
        inc[0] = 0.0
        out[sel] = np.cumsum(inc, axis=0)
    return out


def _solve(a: np.ndarray, b: np.ndarray, unk: list[str], prior: T.Prior, x0: np.ndarray, rows: Rows
           ) -> tuple[np.ndarray, float]:
    """Weighted least squares with the generic prior as rows.  The prior is Gaussian in each term's
    fitted coordinate (log for the thrusts, drag torques and inertias): those rows are linearized at
    the current solution and the problem solved again (PRIOR_PASSES times), the data weighed by the
    previous pass's residual spread."""
    n = len(unk)
    idx = {u: i for i, u in enumerate(unk)}
    ks = [idx[f"k{i}"] for i in range(4)]
    lin_mean, lin_sd, log_terms = _prior_rows(unk, prior, x0)
    offset = np.array([x0[T.INDEX[u]] if u in INERTIAL else 0.0 for u in unk])  # inertial unknowns are deltas
    lin = np.where(log_terms, np.abs(lin_mean) + offset, 0.0)  # the linearization point (the prior mean first)
    sigma = 1.0
    sol = np.zeros(n)
    for _ in range(PRIOR_PASSES):
        rows_p, rhs_p = [], []
        for i in range(n):
            row = np.zeros(n)
            if log_terms[i]:  # (log|u| - log|u0|) / sd, |u| = sign u: linearized at |u| = lin
                sign = 1.0 if lin_mean[i] + offset[i] >= 0 else -1.0
                row[i] = sign / (lin[i] * lin_sd[i])
                rhs = (math.log(abs(lin_mean[i] + offset[i])) - math.log(lin[i]) + 1.0) / lin_sd[i] \
                    - sign * offset[i] / (lin[i] * lin_sd[i])
            else:
                row[i] = 1.0 / lin_sd[i]
                rhs = lin_mean[i] / lin_sd[i]
            rows_p.append(row)
            rhs_p.append(rhs)
        # the rotors are alike: (log k_i - mean_j log k_j) / ROTOR_SPREAD_SD, linearized the same way
        kl = np.maximum(lin[ks], 1e-6)
        proj = np.eye(4) - 0.25
        for r in range(4):
            row = np.zeros(n)
            row[ks] = proj[r] / kl / T.ROTOR_SPREAD_SD
            rows_p.append(row)
            rhs_p.append(-float(proj[r] @ (np.log(kl) - 1.0)) / T.ROTOR_SPREAD_SD)
        aw = np.vstack([a / sigma, np.array(rows_p)])
        bw = np.concatenate([b / sigma, np.array(rhs_p)])
        sol, *_ = np.linalg.lstsq(aw, bw, rcond=None)
        res = a @ sol - b
        sigma = max(float(np.sqrt(np.mean(res ** 2))), 1e-6)
        lin = np.where(log_terms, np.maximum(np.abs(sol + offset), 0.02 * np.abs(lin_mean + offset)), 0.0)
    cost = 0.5 * float(np.sum((a @ sol - b) ** 2)) / len(b)
    return sol, cost


#: passes of `_solve`'s linearized prior
PRIOR_PASSES = 5


def _prior_rows(unk: list[str], prior: T.Prior, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The prior per regression unknown: (mean, sd, log): the mean [the unknown's unit; an inertial
    unknown is the change from x0, so its mean is 0], the sd (in log units where log is true, else
    in the unknown's unit)."""
    mean, sd, log = [], [], []
    k_mean = np.exp(np.mean(np.log(x0[[T.INDEX[f"thrust_at_ref_{i}"] for i in range(1, 5)]])))
    arm = {0: x0[T.INDEX["yaw_drag_arm_ccw"]], 1: x0[T.INDEX["yaw_drag_arm_cw"]]}
    k_sd = T.term("thrust_at_ref_1").prior_sd
    for u in unk:
        if u in T.INDEX:
            t = T.term(u)
            mean.append(0.0 if u in INERTIAL else x0[T.INDEX[u]])
            sd.append(t.prior_sd)
            log.append(t.log)
        elif u.startswith("k"):
            mean.append(k_mean)
            sd.append(k_sd)
            log.append(True)
        else:  # c_i: the drag torque at W0, thrust times the signed drag arm
            i = int(u[1:])
            mean.append(arm[0 if i in CCW_ROTORS else 1] * (1.0 if i in CCW_ROTORS else -1.0) * k_mean)
            sd.append(math.hypot(k_sd, T.term("yaw_drag_arm_ccw").prior_sd))
            log.append(True)
    return np.array(mean), np.array(sd), np.array(log)


def _to_terms(sol: np.ndarray, unk: list[str], x0: np.ndarray) -> np.ndarray:
    x = x0.copy()
    v = dict(zip(unk, sol))
    for nm in INERTIAL:
        x[T.INDEX[nm]] = x0[T.INDEX[nm]] + v[nm]
    k = np.array([v[f"k{i}"] for i in range(4)])
    k = np.maximum(k, 0.05 * max(float(np.max(k)), 1e-3))
    c = np.array([v[f"c{i}"] for i in range(4)])
    for i in range(4):
        x[T.INDEX[f"thrust_at_ref_{i + 1}"]] = k[i]
    ccw = [i for i in range(4) if i in CCW_ROTORS]
    cw = [i for i in range(4) if i not in CCW_ROTORS]
    arm_ccw = float(np.sum(c[ccw]) / np.sum(k[ccw]))
    arm_cw = float(-np.sum(c[cw]) / np.sum(k[cw]))
    for name, a in (("yaw_drag_arm_ccw", arm_ccw), ("yaw_drag_arm_cw", arm_cw)):
        x[T.INDEX[name]] = a if a > 0 else x0[T.INDEX[name]]
    for nm in FRICTION:
        x[T.INDEX[nm]] = max(v[nm], 0.0)
    return T.clip(x)
