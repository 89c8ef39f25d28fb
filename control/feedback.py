"""State feedback on (rate, angle error, integral of angle error) per channel.

The run-time half of the LQR, LQIR, LQIR-DG and the authors' designs: the gains come
from a pure design function; this class only applies them at the controller period.
An optional fourth column acts on the integral of the rate (the authors' 4-state form).
"""

from __future__ import annotations

import math

import numpy as np

from quad3dof.control.linalg import matrix, positive


class StateFeedback:
    """acc = -K [rate, angle - ref, integral(angle - ref) (, integral(rate))], then torques.

    Args:
        gains: (3, 3) or (3, 4), rows roll, pitch, yaw [rad/s^2 per state unit].
        to_torque: (3, 3) map from the acceleration commands to (L, M, N) [N m].
        period_s: controller period [s] (the integrators' step).
        u_max: saturation of each acceleration command [rad/s^2]; None for none.  The
            integrators stop while their channel is saturated (anti-windup).
    """

    def __init__(self, gains, to_torque, period_s: float, u_max: float | None = None) -> None:
        gains = np.asarray(gains, dtype=float)
        if gains.ndim != 2 or gains.shape[0] != 3 or gains.shape[1] not in (3, 4):
            raise ValueError(f"gains must be a (3, 3) or (3, 4) matrix, got shape {gains.shape}")
        self.gains = matrix(gains, gains.shape, "gains")
        self._to_torque = matrix(to_torque, (3, 3), "to_torque")
        self.period_s = positive(period_s, "period_s")
        self.u_max = None if u_max is None else positive(u_max, "u_max")
        self._k = [gains[:, j].copy() for j in range(gains.shape[1])]
        self._z = np.zeros(3)
        self._zr = np.zeros(3)

    def reset(self) -> None:
        """Zero the integrators."""
        self._z[:] = 0.0
        self._zr[:] = 0.0

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m]; the yaw error is wrapped to [-pi, pi)."""
        e = y[:3] - ref
        e[2] = (e[2] + math.pi) % (2.0 * math.pi) - math.pi
        rate = y[3:]
        acc = -(self._k[0] * rate + self._k[1] * e + self._k[2] * self._z)
        if len(self._k) == 4:
            acc -= self._k[3] * self._zr
        if self.u_max is not None:
            free = np.abs(acc) < self.u_max
            acc = np.clip(acc, -self.u_max, self.u_max)
            self._z += self.period_s * e * free
            self._zr += self.period_s * rate * free
        else:
            self._z += self.period_s * e
            self._zr += self.period_s * rate
        return self._to_torque @ acc


class MimoFeedback:
    """u = -K x over all channels at once, x = (p, phi - ref, z_phi, q, theta - ref, z_theta,
    r, psi - ref, z_psi), K (3, 9) giving torques (L, M, N) [N m] directly.

    Args:
        gains: (3, 9) gains [N m per state unit].
        period_s: controller period [s].
    """

    def __init__(self, gains, period_s: float) -> None:
        self.gains = matrix(gains, (3, 9), "gains")
        self.period_s = positive(period_s, "period_s")
        self._z = np.zeros(3)
        self._x = np.zeros(9)

    def reset(self) -> None:
        """Zero the integrators."""
        self._z[:] = 0.0

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m]; the yaw error is wrapped to [-pi, pi)."""
        e = y[:3] - ref
        e[2] = (e[2] + math.pi) % (2.0 * math.pi) - math.pi
        x = self._x
        x[0::3], x[1::3], x[2::3] = y[3:], e, self._z
        self._z += self.period_s * e
        return -(self.gains @ x)
