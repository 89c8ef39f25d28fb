"""LQR and LQR with integral action (LQIR), continuous and for the sampled loop.

Per channel, x = (rate, angle) with the angular-acceleration command as input (unit
input gain), and the integral-augmented state x_a = (rate, angle - ref, integral of
(angle - ref)), the 3-state reading of conventions.md.  Continuous designs solve the
continuous algebraic Riccati equation; sampled designs discretize (rate, angle) with a
zero-order hold at the controller period T, append the integrator as the controller
implements it, z[k+1] = z[k] + T (angle[k] - ref[k]), and solve the discrete one.

The Riccati equations are SciPy's solvers, the ones python-control's `lqr`/`dlqr` call
without slycot; calling them here keeps python-control (1-2 s to import) off a run's way to
its first tick.  tests/test_control.py holds these designs against python-control's.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from quad3dof.control.base import ChannelModel
from quad3dof.control.linalg import positive, weight


def augmented_continuous(channel: ChannelModel) -> tuple[np.ndarray, np.ndarray]:
    """(rate, angle, integral of angle) model, (3, 3) and (3, 1)."""
    a = np.zeros((3, 3))
    a[:2, :2] = channel.a
    a[2, 1] = 1.0
    b = np.zeros((3, 1))
    b[:2] = channel.b
    return a, b


def discrete(channel: ChannelModel, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretization of (rate, angle), (2, 2) and (2, 1)."""
    period_s = positive(period_s, "period_s")
    n, m = channel.b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = channel.a
    block[:n, n:] = channel.b
    phi = scipy.linalg.expm(block * period_s)  # exp([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]]
    return phi[:n, :n], phi[:n, n:]


def care(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous LQR of (A, B) with weights Q, R: K = R^-1 B' S, S, eig(A - B K)."""
    s = scipy.linalg.solve_continuous_are(a, b, q, r)
    k = np.linalg.solve(r, b.T @ s)
    return k, s, np.linalg.eigvals(a - b @ k)


def dare(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete LQR of (A, B) with weights Q, R: K = (R + B' S B)^-1 B' S A, S, eig(A - B K)."""
    s = scipy.linalg.solve_discrete_are(a, b, q, r)
    k = np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a)
    return k, s, np.linalg.eigvals(a - b @ k)


def augmented_discrete(channel: ChannelModel, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretization of (rate, angle) plus the integrator row, (3, 3) and (3, 1)."""
    a2, b2 = discrete(channel, period_s)
    ad = np.zeros((3, 3))
    bd = np.zeros((3, 1))
    ad[:2, :2] = a2
    bd[:2] = b2
    ad[2] = (0.0, period_s, 1.0)
    return ad, bd


def lqr(channel: ChannelModel, q, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous LQR on (rate, angle): K (1, 2), S, closed-loop poles E."""
    k, s, e = care(channel.a, channel.b, weight(q, 2, "q"), np.array([[positive(r, "r")]]))
    return np.asarray(k), np.asarray(s), np.asarray(e)


def dlqr(channel: ChannelModel, q, r: float, period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sampled-loop LQR on (rate, angle): K (1, 2), S, closed-loop eigenvalues E (z-plane)."""
    ad, bd = discrete(channel, period_s)
    k, s, e = dare(ad, bd, weight(q, 2, "q"), np.array([[positive(r, "r")]]))
    return np.asarray(k), np.asarray(s), np.asarray(e)


def lqir(channel: ChannelModel, q, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous LQIR on (rate, angle, integral): K (1, 3), S, closed-loop poles E."""
    a, b = augmented_continuous(channel)
    k, s, e = care(a, b, weight(q, 3, "q"), np.array([[positive(r, "r")]]))
    return np.asarray(k), np.asarray(s), np.asarray(e)


def dlqir(channel: ChannelModel, q, r: float, period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sampled-loop LQIR of one channel.

    Args:
        channel: the (rate, angle) model with unit input gain.
        q: 3 weights on (rate, angle, integral) or a (3, 3) matrix.
        r: input weight (> 0).
        period_s: controller period [s].

    Returns:
        K (1, 3) gains to the acceleration command [rad/s^2 per state], the Riccati
        solution S (3, 3) and the closed-loop eigenvalues E (3,) (z-plane).
    """
    ad, bd = augmented_discrete(channel, period_s)
    k, s, e = dare(ad, bd, weight(q, 3, "q"), np.array([[positive(r, "r")]]))
    return np.asarray(k), np.asarray(s), np.asarray(e)
