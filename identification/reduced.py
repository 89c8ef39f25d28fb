"""The paper's reduced model: the corrected Gamma model (eq. 1-4) plus the rig's extras,
simulated for many parameter sets and logs at once (RK4; compiled in `fastsim`, the numpy
version `simulate_reference` kept as its reference).  `identification.gamma` fits it.

State per log: (phi, theta, psi, p, q, r) and, with a motor lag, the four rotor speeds.
Inputs: the logged rotor commands, held over each row.  Torques follow from
b d_cg (O2^2 - O4^2), b d_cg (O1^2 - O3^2), d (O1^2 - O2^2 + O3^2 - O4^2) with b, d and
d_cg held fixed (attitude data fix input gains and inertia only up to a common scale).

Extras (acceleration units, like the authors' A/B/C constants):
    pendulum  k_roll sin(phi) cos(theta), k_pitch sin(theta)   (CG above the pivot) [rad/s^2]
    offset    o_roll, o_pitch times cos(phi) cos(theta)     (CG off the axes; the authors' A6, B6) [rad/s^2]
    viscous   -c_axis * rate                                   [1/s]
    coulomb   -f_axis * tanh(rate / 0.05 rad/s)                [rad/s^2]
    motor     first-order lag of each rotor speed, tau_motor   [s]
Locked axes have zero acceleration.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from quad3dof.identification import fastsim
from quad3dof.identification.logs import Log
from quad3dof.twin.gamma import Gamma
from quad3dof.twin import model
from quad3dof.twin.model import AXES
from quad3dof.twin.units import rpm_to_rad_s

EXTRA_GROUPS = {
    "cg": ("k_roll", "k_pitch", "o_roll", "o_pitch"),
    "viscous": ("c_roll", "c_pitch", "c_yaw"),
    "coulomb": ("f_roll", "f_pitch", "f_yaw"),
    "motor": ("tau_motor",),
}
UNITS = {**{n: "1/(kg m^2)" for n in ("G3", "G4", "G8", "G11")},
         **{n: "-" for n in ("G1", "G2", "G5", "G6", "G7", "G9", "G10")},
         "k_roll": "rad/s^2", "k_pitch": "rad/s^2", "o_roll": "rad/s^2", "o_pitch": "rad/s^2",
         "c_roll": "1/s", "c_pitch": "1/s", "c_yaw": "1/s",
         "f_roll": "rad/s^2", "f_pitch": "rad/s^2", "f_yaw": "rad/s^2", "tau_motor": "s"}
COULOMB_SMOOTH = 0.05  # [rad/s]
PITCH_CLAMP = 1.45  # [rad], 83 deg
RATE_CLAMP = 50.0  # [rad/s]
SUBSTEPS = 1  # RK4 steps per log row (RK4 at 10-20 ms: error far below the AHRS noise)


@dataclasses.dataclass(frozen=True)
class Constants:
    """Held fixed: thrust factor b [N s^2/rad^2], drag factor d [N m s^2/rad^2], arm d_cg [m]."""

    b: float
    d: float
    d_cg: float

    def __post_init__(self) -> None:
        for name in ("b", "d", "d_cg"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected a positive number, found {getattr(self, name)!r}")


@functools.cache
def mjcf_constants() -> Constants:
    """The MJCF's mixer constants (models/quad3dof.xml: thrust_factor_b, drag_factor_d and the
    rotor sites' arm; Table 1's b, d and d_cg), the one source the reduced model reads them from."""
    r = model.build("handbook").rotors
    return Constants(r.b, r.d, r.d_cg)


def default_values(gamma: Gamma) -> dict[str, float]:
    """Every model parameter: the Gamma given, extras off (zero), motor lag off."""
    vals = gamma.as_dict()
    for names in EXTRA_GROUPS.values():
        for n in names:
            vals[n] = 0.0
    return vals


@dataclasses.dataclass
class Batch:
    """Logs packed for simulation: windows padded to the longest one.

    Attributes:
        logs: the logs.
        n: rows simulated per log (window length), (L,).
        x0: initial (phi, theta, psi, p, q, r) (L, 6).
        omega_rad_s: rotor commands (L, N, 4) [rad/s], padded by repetition.
        free: (L, 3) 1 where the axis is free.
        dt: row spacing per log (L,) [s].
        euler_out: (L,) True where the log's rates are Euler rates.
    """

    logs: list[Log]
    n: np.ndarray
    x0: np.ndarray
    omega_rad_s: np.ndarray
    free: np.ndarray
    dt: np.ndarray
    euler_out: np.ndarray

    @classmethod
    def pack(cls, logs: list[Log]) -> Batch:
        n = np.array([lg.window[1] - lg.window[0] for lg in logs])
        big = int(n.max())
        x0 = np.zeros((len(logs), 6))
        om = np.zeros((len(logs), big, 4))
        free = np.zeros((len(logs), 3))
        for i, lg in enumerate(logs):
            a, b = lg.window
            x0[i, :3] = lg.attitude[a]
            x0[i, 3:] = lg.body_rates()[a]
            for j, axis in enumerate(AXES):
                free[i, j] = axis in lg.free
            x0[i, 3:] *= free[i]
            if lg.omega_rpm is None:
                raise ValueError(f"{lg.source}: a log without rotor commands cannot be simulated")
            seg = rpm_to_rad_s(lg.omega_rpm[a:b])
            om[i, :len(seg)] = seg
            om[i, len(seg):] = seg[-1]
        return cls(logs, n, x0, om, free, np.array([lg.sample_time_s for lg in logs]),
                   np.array([lg.rate_kind == "euler_rates" for lg in logs]))


def _rhs(x, w, P, c: Constants, free):
    """Derivative of (phi, theta, psi, p, q, r) for batched parameters.

    x (B, L, 6), w actual rotor speeds (B, L, 4) [rad/s], P: dict of (B, 1) arrays.
    """
    phi, th = x[..., 0], x[..., 1]
    p, q, r = x[..., 3], x[..., 4], x[..., 5]
    w2 = w * w
    L = c.b * c.d_cg * (w2[..., 1] - w2[..., 3])
    M = c.b * c.d_cg * (w2[..., 0] - w2[..., 2])
    N = c.d * (w2[..., 0] - w2[..., 1] + w2[..., 2] - w2[..., 3])
    o_r = w[..., 0] - w[..., 1] + w[..., 2] - w[..., 3]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th)
    pd = P["G1"] * p * q - P["G2"] * q * r + P["G3"] * L + P["G4"] * N + P["G5"] * q * o_r
    qd = P["G6"] * p * r - P["G7"] * (p * p - r * r) + P["G8"] * M - P["G9"] * p * o_r
    rd = P["G10"] * p * q - P["G1"] * q * r + P["G4"] * L + P["G11"] * N
    pd = pd + P["k_roll"] * sp * ct + P["o_roll"] * cp * ct - P["c_roll"] * p \
        - P["f_roll"] * np.tanh(p / COULOMB_SMOOTH)
    qd = qd + P["k_pitch"] * st + P["o_pitch"] * cp * ct - P["c_pitch"] * q - P["f_pitch"] * np.tanh(q / COULOMB_SMOOTH)
    rd = rd - P["c_yaw"] * r - P["f_yaw"] * np.tanh(r / COULOMB_SMOOTH)
    pd, qd, rd = pd * free[..., 0], qd * free[..., 1], rd * free[..., 2]
    s = q * sp + r * cp
    return np.stack([p + s * np.tan(th), q * cp - r * sp, s / ct, pd, qd, rd], axis=-1)


def simulate_reference(batch: Batch, params: dict[str, np.ndarray], c: Constants) -> np.ndarray:
    """`simulate` in numpy, all logs stepped together (a Python loop over rows): the
    reference the compiled version is tested against."""
    bsz = len(next(iter(params.values())))
    P = {k: np.asarray(v, dtype=float).reshape(bsz, 1) for k, v in params.items()}
    nmax = batch.omega_rad_s.shape[1]
    x = np.broadcast_to(batch.x0, (bsz,) + batch.x0.shape).copy()
    free = batch.free[None]
    h = (batch.dt / SUBSTEPS)[None, :, None]
    tau = P["tau_motor"]
    lag = bool(np.any(tau > 0))
    w = np.broadcast_to(batch.omega_rad_s[:, 0], (bsz,) + batch.omega_rad_s[:, 0].shape).copy()
    out = np.empty((bsz, len(batch.logs), nmax, 6))
    alpha = None
    for k in range(nmax):
        out[:, :, k, :3] = x[..., :3]
        out[:, :, k, 3:] = x[..., 3:]
        cmd = batch.omega_rad_s[None, :, k]
        for _ in range(SUBSTEPS):
            if lag:
                if alpha is None:
                    step = batch.dt[None, :] / SUBSTEPS
                    alpha = np.where(tau > 0, 1.0 - np.exp(-step / np.maximum(tau, 1e-9)), 1.0)
                w = w + alpha[..., None] * (cmd - w)
            else:
                w = np.broadcast_to(cmd, w.shape)
            k1 = _rhs(x, w, P, c, free)
            k2 = _rhs(x + 0.5 * h * k1, w, P, c, free)
            k3 = _rhs(x + 0.5 * h * k2, w, P, c, free)
            k4 = _rhs(x + h * k3, w, P, c, free)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            # keep diverging candidates finite (far from the data anyway): pitch short of
            # gimbal lock, rates bounded
            x[..., 1] = np.clip(x[..., 1], -PITCH_CLAMP, PITCH_CLAMP)
            x[..., 3:] = np.clip(np.nan_to_num(x[..., 3:], nan=0.0), -RATE_CLAMP, RATE_CLAMP)
    # rates as the logs hold them
    eu = batch.euler_out[None, :, None, None]
    phi, th = out[..., 0], out[..., 1]
    p, q, r = out[..., 3], out[..., 4], out[..., 5]
    s = q * np.sin(phi) + r * np.cos(phi)
    euler = np.stack([p + s * np.tan(th), q * np.cos(phi) - r * np.sin(phi), s / np.cos(th)], axis=-1)
    out[..., 3:] = np.where(eu, euler, out[..., 3:])
    return out


#: the parameters in each axis's equation of `_rhs`.  A locked axis's equation is multiplied
#: by 0, so a log's trajectory does not depend on the parameters of its locked axes' equations
#: alone (its locked rates stay exactly 0 whatever they are); tau_motor is in none, it acts on all.
EQUATION_PARAMS = {"roll": ("G1", "G2", "G3", "G4", "G5", "k_roll", "o_roll", "c_roll", "f_roll"),
                   "pitch": ("G6", "G7", "G8", "G9", "k_pitch", "o_pitch", "c_pitch", "f_pitch"),
                   "yaw": ("G10", "G1", "G4", "G11", "c_yaw", "f_yaw")}


def acts_on(name: str, free: tuple[str, ...]) -> bool:
    """Whether parameter `name` can change the trajectory of a log with these free axes."""
    if not any(name in ps for ps in EQUATION_PARAMS.values()):
        return True
    return any(name in EQUATION_PARAMS[a] for a in free)


def simulate(batch: Batch, params: dict[str, np.ndarray], c: Constants, window_only: bool = False,
             parallel: bool = False, active: np.ndarray | None = None) -> np.ndarray:
    """Trajectories for B parameter sets: (B, L, N, 6) of (phi, theta, psi, rate1..3), where
    the rates are Euler rates for logs whose rates are Euler rates, body rates otherwise.

    params: every name of `fastsim.PARAM_NAMES` (the Gamma and the extras), each (B,) or a
    scalar.  Compiled (`fastsim`), same numbers as `simulate_reference` to rounding.
    window_only: simulate each log only over its window (rows batch.n[i]); the padded rows
    after it are NaN.  parallel: spread the trajectories over numba's threads; the result
    does not depend on it (off by default: on the loaded 2-core machine the fit's batches
    ran no faster with it, bench/identify_speed.py).  active: (B, L) bool, simulate only
    these trajectories (the others are NaN); the motor lag is still switched on for the whole
    batch when any parameter set has tau_motor > 0, as without it.
    """
    bsz = max(np.size(params[k]) for k in fastsim.PARAM_NAMES)
    P = np.empty((bsz, len(fastsim.PARAM_NAMES)))
    for j, k in enumerate(fastsim.PARAM_NAMES):
        P[:, j] = np.asarray(params[k], dtype=float).reshape(-1)
    nl, nmax = batch.omega_rad_s.shape[:2]
    rows = np.asarray(batch.n, dtype=np.int64) if window_only else np.full(nl, nmax, dtype=np.int64)
    out = np.full((bsz, nl, nmax, 6), np.nan) if window_only or active is not None else np.empty((bsz, nl, nmax, 6))
    active = np.ones((bsz, nl), dtype=np.bool_) if active is None else np.ascontiguousarray(active, dtype=np.bool_)
    if active.shape != (bsz, nl):
        raise ValueError(f"active: shape {active.shape}, not (parameter sets, logs) = {(bsz, nl)}")
    run = fastsim._run_parallel if parallel else fastsim._run_serial
    run(P, np.ascontiguousarray(batch.x0, dtype=float), np.ascontiguousarray(batch.omega_rad_s, dtype=float),
        np.ascontiguousarray(batch.free, dtype=float), np.ascontiguousarray(batch.dt, dtype=float),
        np.ascontiguousarray(batch.euler_out, dtype=np.bool_), rows, active, bool(np.any(P[:, fastsim.TAU] > 0)),
        c.b * c.d_cg, float(c.d), SUBSTEPS, COULOMB_SMOOTH, PITCH_CLAMP, RATE_CLAMP, out)
    return out
