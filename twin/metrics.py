"""Run metrics: per-axis RMSE, ITSE of eq. (28), peak error, saturation time."""

from __future__ import annotations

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


def summary(traj: Trajectory, free: tuple[str, ...], settle_window_s: float = 5.0) -> dict:
    """Metrics of a run, free axes only, in interface units (deg, s).

    Returns:
        {"rmse_deg": {axis: ...}, "peak_error_deg": {...}, "final_error_deg": {...},
         "itse": ..., "saturation_time_s": ..., "duration_s": ...}; final error is the
        mean |error| over the last settle_window_s seconds.
    """
    e = np.degrees(angle_error_rad(traj))
    dt = 1.0 / traj.rate_hz
    n_last = max(1, min(len(e), int(round(settle_window_s / dt))))
    out = {"rmse_deg": {}, "peak_error_deg": {}, "final_error_deg": {}}
    for i, axis in enumerate(AXES):
        if axis not in free or len(e) == 0:
            continue
        out["rmse_deg"][axis] = float(np.sqrt(np.mean(e[:, i] ** 2)))
        out["peak_error_deg"][axis] = float(np.max(np.abs(e[:, i])))
        out["final_error_deg"][axis] = float(np.mean(np.abs(e[-n_last:, i])))
    out["itse"] = itse(traj)
    out["saturation_time_s"] = float(np.count_nonzero(traj.saturated) * dt)
    out["duration_s"] = float(len(e) * dt)
    return out
