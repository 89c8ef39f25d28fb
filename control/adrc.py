"""Linear ADRC per axis: an extended-state observer with bandwidth parametrization.

Each axis is taken as rate' = b0 a + f, with a the acceleration command and f the total
disturbance (gravity, friction, coupling, model error).  A reduced-order ESO driven by
the AHRS rate estimates (rate, f) with gains (2 w_o, w_o^2); the control law is
a = (w_c^2 (ref - angle) - 2 w_c rate_hat - f_hat) / b0 (Gao's bandwidth
parametrization).  The observer is discretized exactly (zero-order hold of the command
and the measured rate over the controller period), so any observer bandwidth is stable.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg

from quad3dof.control.linalg import matrix, positive, three


@dataclasses.dataclass(frozen=True)
class AdrcGains:
    """Bandwidths per axis.

    Attributes:
        omega_c: controller bandwidth (roll, pitch, yaw) [rad/s].
        omega_o: observer bandwidth [rad/s].
        b0: input gain estimate [-] (1: acceleration units).
        u_max: acceleration command limit [rad/s^2] (None: none).
    """

    omega_c: tuple[float, float, float]
    omega_o: tuple[float, float, float]
    b0: float = 1.0
    u_max: float | None = None

    def __post_init__(self) -> None:
        for name in ("omega_c", "omega_o"):
            object.__setattr__(self, name, three(getattr(self, name), f"AdrcGains.{name}", strict=True))
        positive(self.b0, "AdrcGains.b0")
        if self.u_max is not None:
            positive(self.u_max, "AdrcGains.u_max")


class Adrc:
    """Three ADRC loops at a fixed period.

    Args:
        gains: bandwidths.
        to_torque: (3, 3) map from accelerations to torques.
        period_s: controller period [s].
    """

    def __init__(self, gains: AdrcGains, to_torque, period_s: float) -> None:
        self.gains = gains
        self._to_torque = matrix(to_torque, (3, 3), "to_torque")
        self.period_s = positive(period_s, "period_s")
        wo = np.array(gains.omega_o)
        wc = np.array(gains.omega_c)
        # per-tick work on 3 axes is cheaper on Python floats than in numpy; each axis's
        # arithmetic is the numpy expression's, in the same order (the observer's 2 x 2
        # products stay numpy's: BLAS fuses their multiply-adds)
        self._kp, self._kd = (wc * wc).tolist(), (2.0 * wc).tolist()
        # per axis: [w, f]' = F [w, f] + G [a, rate], F = [[-l1, 1], [-l2, 0]], G = [[b0, l1], [0, l2]]
        self._phi, self._gam = [], []
        for w in wo:
            l1, l2 = 2.0 * w, w * w
            big = np.zeros((4, 4))
            big[:2, :2] = [[-l1, 1.0], [-l2, 0.0]]
            big[:2, 2:] = [[gains.b0, l1], [0.0, l2]]
            ex = scipy.linalg.expm(big * self.period_s)
            self._phi.append(ex[:2, :2])
            self._gam.append(ex[:2, 2:])
        self._w = [0.0, 0.0, 0.0]
        self._f = [0.0, 0.0, 0.0]
        self._a = [0.0, 0.0, 0.0]
        self._prev_rate = [0.0, 0.0, 0.0]
        self._first = True

    def reset(self) -> None:
        """Zero the observer."""
        self._w = [0.0, 0.0, 0.0]
        self._f = [0.0, 0.0, 0.0]
        self._a = [0.0, 0.0, 0.0]
        self._first = True

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m]."""
        b0 = self.gains.b0
        yl, rl = y.tolist(), ref.tolist()
        rate = yl[3:6]
        w, f = self._w, self._f
        if self._first:
            w = rate
            self._first = False
        else:  # observer update over the last period, with the command that was held
            a, prev = self._a, self._prev_rate
            w, f = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            for i in range(3):
                s0, s1 = self._phi[i].dot(np.array((self._w[i], self._f[i]))).tolist()
                g0, g1 = self._gam[i].dot(np.array((a[i], prev[i]))).tolist()
                w[i], f[i] = s0 + g0, s1 + g1
        self._w, self._f = w, f
        self._prev_rate = rate
        e = [rl[0] - yl[0], rl[1] - yl[1], (rl[2] - yl[2] + math.pi) % (2.0 * math.pi) - math.pi]
        kp, kd = self._kp, self._kd
        a = [(kp[i] * e[i] - kd[i] * w[i] - f[i]) / b0 for i in range(3)]
        u = self.gains.u_max
        if u is not None:
            lo = -u
            a = [lo if v < lo else u if v > u else v for v in a]  # np.clip, NaN kept
        self._a = a
        return self._to_torque.dot(np.array(a))
