"""Run metrics: per-axis RMSE, ITSE of eq. (28), peak error, saturation time."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quad3dof.twin.loop import Trajectory
from quad3dof.twin.model import AXES


def angle_error_rad(traj: Trajectory) -> np.ndarray:
    """Set-point minus true angle (n, 3) [rad], yaw wrapped to [-pi, pi)."""
    e = traj.ref - traj.state[:, :3]
    e[:, 2] = (e[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
    return e


def itse(traj: Trajectory) -> float:
    """Eq. (28): integral of t (x_sp - x)'(x_sp - x) dt over x = (p, phi, q, theta, r, psi).

    Rates have a zero set-point; angles in rad, rates in rad/s; trapezoidal in t [s].
    """
    e2 = np.sum(angle_error_rad(traj) ** 2, axis=1) + np.sum(traj.state[:, 3:] ** 2, axis=1)
    y = traj.t_s * e2
    return float(np.sum((y[1:] + y[:-1]) * np.diff(traj.t_s)) / 2.0) if len(y) > 1 else 0.0


@dataclasses.dataclass(frozen=True)
class GameWeights:
    """Weights of the game cost, eq. (21), per channel on (rate, angle error, integral).

    Attributes:
        q: (roll, pitch, yaw) weights, 3 each.
        r: control weight.
        r_d: disturbance weight.
        input_matrix: rate rows of B (3, 3) [1/(kg m^2)], to turn torques into the
            accelerations the weights are for.
    """

    q: tuple[tuple[float, float, float], ...]
    r: float
    r_d: float
    input_matrix: np.ndarray


def _trapz(y: np.ndarray, dt: float) -> float:
    return float((np.sum(y) - 0.5 * (y[0] + y[-1])) * dt) if len(y) > 1 else 0.0


def game_cost(traj: Trajectory, weights: GameWeights, disturbance_torque_nm: np.ndarray) -> float:
    """Eq. (21) along the run: integral of x_a'Q x_a + u'R u - d'R_d d over the three channels.

    x_a = (rate, angle - ref, integral of (angle - ref)) [SI]; u and d are the torque
    command and the applied disturbance torque as angular accelerations [rad/s^2].
    """
    dt = 1.0 / traj.rate_hz
    e = -angle_error_rad(traj)
    z = np.cumsum(e, axis=0) * dt
    u = traj.torque_cmd_nm @ weights.input_matrix.T
    d = disturbance_torque_nm @ weights.input_matrix.T
    total = np.zeros(len(e))
    for i in range(3):
        q = weights.q[i]
        total += q[0] * traj.state[:, 3 + i] ** 2 + q[1] * e[:, i] ** 2 + q[2] * z[:, i] ** 2
        total += weights.r * u[:, i] ** 2 - weights.r_d * d[:, i] ** 2
    return _trapz(total, dt)


def settling_time_s(t_s: np.ndarray, ref: np.ndarray, err: np.ndarray, band_frac: float = 0.05,
                    band_min: float = 0.5) -> float | None:
    """Time from the last set-point change (or t = 0) until |err| stays inside the band.

    Args:
        t_s: times (n,) [s].
        ref: set-point of one axis (n,) [deg].
        err: its error (n,) [deg].
        band_frac: band as a fraction of the step (the set-point change or the initial error).
        band_min: smallest band [deg].

    Returns:
        The settling time [s], or None when the error never stays inside the band.
    """
    changes = np.flatnonzero(np.abs(np.diff(ref)) > 1e-9)
    k0 = int(changes[-1]) + 1 if changes.size else 0
    step = abs(ref[k0] - ref[k0 - 1]) if k0 > 0 else abs(err[0])
    band = max(band_min, band_frac * step)
    outside = np.flatnonzero(np.abs(err[k0:]) > band)
    if outside.size == 0:
        return 0.0
    last = k0 + int(outside[-1])
    if last >= len(err) - 1:
        return None
    return float(t_s[last + 1] - t_s[k0])


SATURATION_FULL_RPM = 100.0  # [rpm] a clip this deep counts as a whole saturated tick


def saturation_depth_s(traj) -> float:
    """Saturation time weighted by depth [s]: each tick counts min(1, clip / 100 rpm) periods,
    with clip the largest amount a rotor command was cut by.  Unlike the count of clipped
    ticks it is continuous in the gains, so a tuner cannot gain by sitting on the ESC limit,
    where the last bit of a command decides between no penalty and a full tick."""
    if getattr(traj, "clip_rpm", None) is None:
        return float(np.count_nonzero(traj.saturated) / traj.rate_hz)
    return float(np.sum(np.minimum(traj.clip_rpm / SATURATION_FULL_RPM, 1.0)) / traj.rate_hz)


@dataclasses.dataclass(frozen=True)
class Metrics:
    """Metrics of a run, free axes only, in interface units.

    Attributes:
        rmse_deg: RMS of the attitude error per axis [deg].
        peak_error_deg: largest |error| per axis [deg].
        final_error_deg: mean |error| over the last settle window per axis [deg].
        settling_time_s: time from the last set-point change until the error stays in its band,
            per axis [s] (None: it never settles).
        control_effort_n2m2s: integral of the squared torque command per axis [N^2 m^2 s].
        itse: eq. (28) [SI].
        game_cost: eq. (21) along the run (None: not computed).
        saturation_time_s: time with a rotor command clipped [s].
        saturation_depth_s: the same weighted by clip depth [s] (`saturation_depth_s`).
        duration_s: the run's length [s].
    """

    rmse_deg: dict[str, float]
    peak_error_deg: dict[str, float]
    final_error_deg: dict[str, float]
    settling_time_s: dict[str, float | None]
    control_effort_n2m2s: dict[str, float]
    itse: float
    game_cost: float | None
    saturation_time_s: float
    saturation_depth_s: float
    duration_s: float


def summary(traj: Trajectory, free: tuple[str, ...], settle_window_s: float = 5.0,
            game: GameWeights | None = None, disturbance_torque_nm: np.ndarray | None = None) -> Metrics:
    """Metrics of a run, free axes only, in interface units (deg, s): the final error is the
    mean |error| over the last settle_window_s seconds, the control effort the integral of the
    squared torque command."""
    e = np.degrees(angle_error_rad(traj))
    dt = 1.0 / traj.rate_hz
    n_last = max(1, min(len(e), int(round(settle_window_s / dt))))
    rmse, peak, final, settle, effort = {}, {}, {}, {}, {}
    ref_deg = np.degrees(traj.ref)
    for i, axis in enumerate(AXES):
        if axis not in free or len(e) == 0:
            continue
        rmse[axis] = float(np.sqrt(np.mean(e[:, i] ** 2)))
        peak[axis] = float(np.max(np.abs(e[:, i])))
        final[axis] = float(np.mean(np.abs(e[-n_last:, i])))
        settle[axis] = settling_time_s(traj.t_s, ref_deg[:, i], e[:, i])
        effort[axis] = _trapz(traj.torque_cmd_nm[:, i] ** 2, dt)
    cost = None
    if game is not None and len(e):
        cost = game_cost(traj, game, traj.torque_dist_nm if disturbance_torque_nm is None else disturbance_torque_nm)
    return Metrics(rmse, peak, final, settle, effort, itse(traj), cost, float(np.count_nonzero(traj.saturated) * dt),
                   saturation_depth_s(traj), float(len(e) * dt))
