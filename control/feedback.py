"""State feedback on (rate, angle error, integral of angle error) per channel.

The run-time half of the LQR, LQIR, LQIR-DG and the authors' designs: the gains come
from a pure design function; this class only applies them at the controller period.
An optional fourth column acts on the integral of the rate (the authors' 4-state form).
"""

from __future__ import annotations

import math

import numpy as np

from quad3dof.control.base import TorqueMapped
from quad3dof.control.linalg import matrix, positive


class StateFeedback(TorqueMapped):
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
        # per-tick work on 3 channels is cheaper on Python floats than in numpy; each
        # channel's arithmetic is the numpy expression's, in the same order
        self._k = [tuple(gains[:, j].tolist()) for j in range(gains.shape[1])]
        self._z = [0.0, 0.0, 0.0]
        self._zr = [0.0, 0.0, 0.0]

    def reset(self) -> None:
        """Zero the integrators."""
        self._z = [0.0, 0.0, 0.0]
        self._zr = [0.0, 0.0, 0.0]

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m]; the yaw error is wrapped to [-pi, pi)."""
        y0, y1, y2, p, q, r = y.tolist()
        r0, r1, r2 = ref.tolist()
        e0, e1, e2 = y0 - r0, y1 - r1, (y2 - r2 + math.pi) % (2.0 * math.pi) - math.pi
        (z0, z1, z2), (k0, k1, k2) = self._z, self._k[:3]
        acc = [-(k0[0] * p + k1[0] * e0 + k2[0] * z0), -(k0[1] * q + k1[1] * e1 + k2[1] * z1),
               -(k0[2] * r + k1[2] * e2 + k2[2] * z2)]
        zr0, zr1, zr2 = self._zr
        if len(self._k) == 4:
            k3 = self._k[3]
            acc = [acc[0] - k3[0] * zr0, acc[1] - k3[1] * zr1, acc[2] - k3[2] * zr2]
        dt = self.period_s
        u_max = self.u_max
        if u_max is not None:
            lo = -u_max
            f0, f1, f2 = (1.0 if abs(a) < u_max else 0.0 for a in acc)  # as numpy's bool -> float
            acc = [lo if a < lo else u_max if a > u_max else a for a in acc]  # np.clip, NaN kept
            self._z = [z0 + dt * e0 * f0, z1 + dt * e1 * f1, z2 + dt * e2 * f2]
            self._zr = [zr0 + dt * p * f0, zr1 + dt * q * f1, zr2 + dt * r * f2]
        else:
            self._z = [z0 + dt * e0, z1 + dt * e1, z2 + dt * e2]
            self._zr = [zr0 + dt * p, zr1 + dt * q, zr2 + dt * r]
        return self._to_torque.dot(np.array(acc))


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
        self._z = [0.0, 0.0, 0.0]

    def reset(self) -> None:
        """Zero the integrators."""
        self._z = [0.0, 0.0, 0.0]

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m]; the yaw error is wrapped to [-pi, pi)."""
        yl, rl = y.tolist(), ref.tolist()
        e = [yl[0] - rl[0], yl[1] - rl[1], (yl[2] - rl[2] + math.pi) % (2.0 * math.pi) - math.pi]
        z = self._z
        x = np.array([yl[3], e[0], z[0], yl[4], e[1], z[1], yl[5], e[2], z[2]])
        dt = self.period_s
        self._z = [z[i] + dt * e[i] for i in range(3)]
        return -(self.gains.dot(x))
