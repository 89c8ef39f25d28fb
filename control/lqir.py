"""LQR with integral action (LQIR), designed for the sampled loop.

Per channel the augmented state is x_a = (rate, angle - ref, integral of (angle - ref)),
the 3-state reading of conventions.md.  The design discretizes (A, B) with a zero-order
hold at the controller period T and appends the integrator as implemented,
z[k+1] = z[k] + T (angle[k] - ref[k]); python-control's dlqr gives the gain.
"""

from __future__ import annotations

import dataclasses
import math

import control as ct  # python-control (never this project's folder: see tests/test_packaging.py)
import numpy as np

from quad3dof.control.base import CHANNELS, ChannelModel, acceleration_to_torque
from quad3dof.twin.gamma import Gamma


def _check_weight(q, n: int, name: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = np.diag(q)
    if q.shape != (n, n) or not np.all(np.isfinite(q)):
        raise ValueError(f"{name} must be {n} finite weights or an ({n}, {n}) matrix, got {q.tolist()}")
    if np.any(np.linalg.eigvalsh((q + q.T) / 2) < -1e-12):
        raise ValueError(f"{name} must be positive semi-definite, got {q.tolist()}")
    return q


def augmented_discrete(channel: ChannelModel, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretization of (rate, angle) plus the integrator row, (3, 3) and (3, 1)."""
    if not (math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"period_s must be > 0, got {period_s}")
    sysd = ct.c2d(ct.ss(channel.a, channel.b, np.eye(2), np.zeros((2, 1))), period_s, method="zoh")
    ad = np.zeros((3, 3))
    bd = np.zeros((3, 1))
    ad[:2, :2] = sysd.A
    bd[:2] = sysd.B
    ad[2] = (0.0, period_s, 1.0)
    return ad, bd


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
    q = _check_weight(q, 3, "q")
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"r must be > 0, got {r}")
    ad, bd = augmented_discrete(channel, period_s)
    k, s, e = ct.dlqr(ad, bd, q, np.array([[r]]))
    return np.asarray(k), np.asarray(s), np.asarray(e)


@dataclasses.dataclass(frozen=True)
class LqirWeights:
    """Weights per channel on (rate, angle, integral) and the input weight R.

    The `twin` preset: chosen on the twin at 50 Hz for a well-damped response without
    rotor saturation from 10 deg (closed-loop poles in the README's `quad3dof model`
    table); the controllers issue replaces it with tuned values.
    """

    roll: tuple[float, float, float] = (1.0, 200.0, 200.0)
    pitch: tuple[float, float, float] = (1.0, 200.0, 200.0)
    yaw: tuple[float, float, float] = (1.0, 40.0, 10.0)
    r: float = 1.0


class Lqir:
    """LQR with integral action on each channel, run at a fixed period.

    Args:
        gains: (3, 3) rows K_roll, K_pitch, K_yaw over (rate, angle error, integral).
        gamma: Gamma used to turn accelerations into torques.
        period_s: controller period [s] (the integrator's step).
    """

    def __init__(self, gains: np.ndarray, gamma: Gamma, period_s: float) -> None:
        gains = np.asarray(gains, dtype=float)
        if gains.shape != (3, 3) or not np.all(np.isfinite(gains)):
            raise ValueError(f"gains must be a finite (3, 3) matrix, got {gains.tolist()}")
        self.gains = gains
        self.period_s = float(period_s)
        self._to_torque = acceleration_to_torque(gamma)
        self._k_rate = gains[:, 0].copy()
        self._k_angle = gains[:, 1].copy()
        self._k_int = gains[:, 2].copy()
        self._z = np.zeros(3)

    @classmethod
    def design(cls, gamma: Gamma, channels: tuple[ChannelModel, ...], weights: LqirWeights, period_s: float) -> Lqir:
        """Design the three channels at the given period."""
        rows = [dlqir(ch, getattr(weights, name), weights.r, period_s)[0][0] for name, ch in zip(CHANNELS, channels)]
        return cls(np.array(rows), gamma, period_s)

    def reset(self) -> None:
        """Zero the integrators."""
        self._z[:] = 0.0

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m]; yaw error is wrapped to [-pi, pi)."""
        e = y[:3] - ref
        e[2] = (e[2] + math.pi) % (2.0 * math.pi) - math.pi
        acc = -(self._k_rate * y[3:] + self._k_angle * e + self._k_int * self._z)
        self._z += self.period_s * e
        return self._to_torque @ acc
