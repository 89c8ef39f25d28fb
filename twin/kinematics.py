"""The attitude kinematics of the paper, eq. (9), in one place.

ZYX Euler angles (phi, theta, psi) [rad]; body rates (p, q, r) and Euler-angle rates
(phi_dot, theta_dot, psi_dot) [rad/s].  Both functions take scalars or equal-shaped numpy
arrays (numpy ufuncs only): the MuJoCo state mapping (`twin.state`), the loop's Euler-rate
AHRS, the Gamma model's ODE and every log reader use them.  The two numba kernels
(`identification.fastsim`, `tuning.fastloop`) fuse eq. (9) into their integration step to
share sin and cos with the dynamics; their tests hold them to the numpy reference and to
MuJoCo.
"""

from __future__ import annotations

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
    ct = np.cos(theta)
    return (phi_dot - psi_dot * np.sin(theta),
            theta_dot * np.cos(phi) + psi_dot * np.sin(phi) * ct,
            -theta_dot * np.sin(phi) + psi_dot * np.cos(phi) * ct)


def euler_rates_rows(attitude: np.ndarray, pqr: np.ndarray) -> np.ndarray:
    """`euler_rates` over rows: attitude (n, 3) [rad], body rates (n, 3) -> (n, 3) [rad/s]."""
    return np.column_stack(euler_rates(attitude[:, 0], attitude[:, 1], pqr[:, 0], pqr[:, 1], pqr[:, 2]))


def body_rates_rows(attitude: np.ndarray, euler_dot: np.ndarray) -> np.ndarray:
    """`body_rates` over rows: attitude (n, 3) [rad], Euler rates (n, 3) -> (n, 3) [rad/s]."""
    return np.column_stack(body_rates(attitude[:, 0], attitude[:, 1], euler_dot[:, 0], euler_dot[:, 1],
                                      euler_dot[:, 2]))
