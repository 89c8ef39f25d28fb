"""Unit and orientation conversions, done once at the interfaces.

Interfaces speak degrees, degrees/s and rpm; code speaks rad, rad/s.  MuJoCo stores
quaternions as (w, x, y, z); Rerun and scipy use (x, y, z, w).  `wxyz_to_xyzw` is the
one converter between the two.
"""

from __future__ import annotations

import math

import numpy as np

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)  # [rpm / (rad/s)]
RAD_S_PER_RPM = math.pi / 30.0  # [(rad/s) / rpm]
DEG_PER_RAD = 180.0 / math.pi


def rpm_to_rad_s(omega_rpm):
    """Rotor speed [rpm] -> [rad/s]."""
    return np.asarray(omega_rpm, dtype=float) * RAD_S_PER_RPM


def rad_s_to_rpm(omega_rad_s):
    """Rotor speed [rad/s] -> [rpm]."""
    return np.asarray(omega_rad_s, dtype=float) * RPM_PER_RAD_S


def wxyz_to_xyzw(q_wxyz) -> np.ndarray:
    """Quaternion(s) from MuJoCo order (..., 4) [w x y z] to Rerun/scipy order [x y z w]."""
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def xyzw_to_wxyz(q_xyzw) -> np.ndarray:
    """Quaternion(s) from Rerun/scipy order (..., 4) [x y z w] to MuJoCo order [w x y z]."""
    q = np.asarray(q_xyzw, dtype=float)
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def wrap_deg(angle_deg):
    """Wrap angle(s) [deg] to [-180, 180), as AHRS hardware reports yaw."""
    a = np.asarray(angle_deg, dtype=float)
    return (a + 180.0) % 360.0 - 180.0
