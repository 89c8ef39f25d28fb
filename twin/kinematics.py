"""The attitude kinematics of the paper, eq. (9), in one place.

ZYX Euler angles (phi, theta, psi) [rad]; body rates (p, q, r) and Euler-angle rates
(phi_dot, theta_dot, psi_dot) [rad/s].  Both functions take scalars or equal-shaped numpy
arrays (numpy ufuncs only): the loop's Euler-rate AHRS, the Gamma model's ODE and every log
reader use them.  `body_rates_scalar` is the same inverse on Python floats through `math`
(the MuJoCo state mapping, `twin.state`, calls it every tick, where a numpy ufunc on a
scalar costs ~1 us): one formula, `_body_rates`, behind both, and its tests hold math's sin
and cos to numpy's bit for bit.  The two numba kernels
(`identification.fastsim`, `tuning.fastloop`) fuse eq. (9) into their integration step to
share sin and cos with the dynamics; their tests hold them to the numpy reference and to
MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np


def euler_rates(phi, theta, p, q, r):
    """Eq. (9) as printed: Euler-angle rates from body rates.

    Returns:
        (phi_dot, theta_dot, psi_dot) [rad/s], each shaped like the inputs.
    """
    s = q * np.sin(phi) + r * np.cos(phi)
    return p + s * np.tan(theta), q * np.cos(phi) - r * np.sin(phi), s / np.cos(theta)


def body_rates(phi, theta, phi_dot, theta_dot, psi_dot):
    """The inverse of eq. (9): body rates from Euler-angle rates.

    Returns:
        (p, q, r) [rad/s], each shaped like the inputs.
    """
    return _body_rates(np.sin, np.cos, phi, theta, phi_dot, theta_dot, psi_dot)


def body_rates_scalar(phi: float, theta: float, phi_dot: float, theta_dot: float,
                      psi_dot: float) -> tuple[float, float, float]:
    """`body_rates` on Python floats (math.sin, math.cos), bit for bit the same numbers."""
    return _body_rates(math.sin, math.cos, phi, theta, phi_dot, theta_dot, psi_dot)


def _body_rates(sin, cos, phi, theta, phi_dot, theta_dot, psi_dot):
    """The inverse of eq. (9) with the given sin and cos (numpy's ufuncs or math's)."""
    ct, sp, cp = cos(theta), sin(phi), cos(phi)
    return (phi_dot - psi_dot * sin(theta),
            theta_dot * cp + psi_dot * sp * ct,
            -theta_dot * sp + psi_dot * cp * ct)


def euler_rates_rows(attitude: np.ndarray, pqr: np.ndarray) -> np.ndarray:
    """`euler_rates` over rows: attitude (n, 3) [rad], body rates (n, 3) -> (n, 3) [rad/s]."""
    return np.column_stack(euler_rates(attitude[:, 0], attitude[:, 1], pqr[:, 0], pqr[:, 1], pqr[:, 2]))


def body_rates_rows(attitude: np.ndarray, euler_dot: np.ndarray) -> np.ndarray:
    """`body_rates` over rows: attitude (n, 3) [rad], Euler rates (n, 3) -> (n, 3) [rad/s]."""
    return np.column_stack(body_rates(attitude[:, 0], attitude[:, 1], euler_dot[:, 0], euler_dot[:, 1],
                                      euler_dot[:, 2]))
