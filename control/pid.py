"""PID per axis on the angle error, in angular-acceleration units (paper Table 12).

acc = Kp e + Ki integral(e) + Kd e_dot_f with e = ref - angle, e_dot = -rate (the AHRS
rate, as the rig's chain computes it) through a first-order filter of time constant
tau_d_s, and conditional integration while the output is saturated (anti-windup).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quad3dof.control.base import TorqueMapped
from quad3dof.control.linalg import matrix, positive, three


@dataclasses.dataclass(frozen=True)
class PidGains:
    """Gains of the three axes.

    Attributes:
        kp: (roll, pitch, yaw) [1/s^2].
        ki: [1/s^3].
        kd: [1/s].
        tau_d_s: derivative filter time constant [s] (0: no filter).
        u_max: acceleration command limit [rad/s^2] (None: none).
    """

    kp: tuple[float, float, float]
    ki: tuple[float, float, float]
    kd: tuple[float, float, float]
    tau_d_s: float = 0.02
    u_max: float | None = None

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, three(getattr(self, name), f"PidGains.{name}", strict=False))
        if not (math.isfinite(self.tau_d_s) and self.tau_d_s >= 0):
            raise ValueError(f"PidGains.tau_d_s must be >= 0, got {self.tau_d_s!r}")
        if self.u_max is not None:
            positive(self.u_max, "PidGains.u_max")


class Pid(TorqueMapped):
    """Three independent PIDs run at a fixed period.

    Args:
        gains: the gains.
        to_torque: (3, 3) map from accelerations to torques.
        period_s: controller period [s].
    """

    def __init__(self, gains: PidGains, to_torque, period_s: float) -> None:
        self.gains = gains
        self._to_torque = matrix(to_torque, (3, 3), "to_torque")
        self.period_s = positive(period_s, "period_s")
        # per-tick work on 3 axes is cheaper on Python floats than in numpy; each axis's
        # arithmetic is the numpy expression's, in the same order
        self._kp, self._ki, self._kd = (tuple(np.array(v).tolist()) for v in (gains.kp, gains.ki, gains.kd))
        tau = gains.tau_d_s
        self._alpha = self.period_s / (tau + self.period_s) if tau > 0 else 1.0
        self._z = [0.0, 0.0, 0.0]
        self._d = [0.0, 0.0, 0.0]
        self._first = True

    @property
    def derivative_alpha(self) -> float:
        """The derivative filter's step per tick, T / (tau_d + T) (1 without a filter) [-]."""
        return self._alpha

    def reset(self) -> None:
        """Zero the integrators and the derivative filter."""
        self._z = [0.0, 0.0, 0.0]
        self._d = [0.0, 0.0, 0.0]
        self._first = True

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m]."""
        return self._to_torque.dot(np.array(self._accelerations(y, ref)))

    def _accelerations(self, y: np.ndarray, ref: np.ndarray) -> list[float]:
        """The acceleration commands (3,) [rad/s^2] behind `step`'s torques (advances the state)."""
        yl, rl = y.tolist(), ref.tolist()
        e = [rl[0] - yl[0], rl[1] - yl[1], (rl[2] - yl[2] + math.pi) % (2.0 * math.pi) - math.pi]
        edot = [-yl[3], -yl[4], -yl[5]]
        if self._first:
            d = edot
            self._first = False
        else:
            d, alpha = self._d, self._alpha
            d = [d[i] + alpha * (edot[i] - d[i]) for i in range(3)]
        self._d = d
        z, kp, ki, kd = self._z, self._kp, self._ki, self._kd
        acc = [kp[i] * e[i] + ki[i] * z[i] + kd[i] * d[i] for i in range(3)]
        dt = self.period_s
        if self.gains.u_max is not None:
            u = self.gains.u_max
            lo = -u
            free = [1.0 if abs(acc[i]) < u or sign(acc[i]) != sign(e[i]) else 0.0 for i in range(3)]
            acc = [lo if a < lo else u if a > u else a for a in acc]  # np.clip, NaN kept
            self._z = [z[i] + dt * e[i] * free[i] for i in range(3)]
        else:
            self._z = [z[i] + dt * e[i] for i in range(3)]
        return acc


def sign(x: float) -> float:
    """np.sign on a Python float: 1, -1, 0, or NaN for NaN (which compares unequal to all)."""
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else x
