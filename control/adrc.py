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

from quad3dof.control.base import TorqueMapped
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


class Adrc(TorqueMapped):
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

    @property
    def kp(self) -> tuple[float, float, float]:
        """Per axis w_c^2 [1/s^2]."""
        return (self._kp[0], self._kp[1], self._kp[2])

    @property
    def kd(self) -> tuple[float, float, float]:
        """Per axis 2 w_c [1/s]."""
        return (self._kd[0], self._kd[1], self._kd[2])

    @property
    def observer(self) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """Per axis the ESO's exact discretization (Phi (2, 2), Gamma (2, 2)): [w, f] <- Phi [w, f] +
        Gamma [a, rate] each tick (copies)."""
        return tuple((np.array(p), np.array(g)) for p, g in zip(self._phi, self._gam))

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


class AdrcBlock:
    """The discrete second-order ADRC block of Simulink Control Design (the one the rig ran), per axis.

    Unlike `Adrc`, the extended-state observer runs on the measured output y alone, in
    current-estimator form (Miklosovic, Radke and Gao, "Discrete implementation and
    generalization of the extended state observer", ACC 2006), with its three poles at
    z = beta = exp(-omega_o T):

        x = xp + L (y - xp_1),  L = [1 - beta^3, 3 (1 - beta)^2 (1 + beta) / (2 T), (1 - beta)^3 / T^2]
        u = clip((omega_c^2 (r - x_1) - 2 omega_c x_2 - x_3) / b0, -u_max, u_max)
        xp <- Phi x + Gamma u,  Phi = [[1, T, T^2/2], [0, 1, T], [0, 0, 1]], Gamma = b0 [T^2/2, T, 0]

    from xp = 0, the limited u fed back to the observer.  y, r and u are in whatever units
    the block is wired to (the rig's: degrees in, rad/s^2 out).

    Args:
        omega_c: controller bandwidth [rad/s].
        omega_o: observer bandwidth [rad/s].
        b0: critical gain [u per unit of y'' ].
        period_s: sample time T [s].
        u_max: output limit [u] (inf: none).
        n: number of axes.
    """

    def __init__(self, omega_c: float, omega_o: float, b0: float, period_s: float, u_max: float = math.inf,
                 n: int = 3) -> None:
        t = positive(period_s, "period_s")
        self.kp, self.kd = positive(omega_c, "omega_c") ** 2, 2.0 * omega_c
        self.b0 = float(b0)
        if not (math.isfinite(self.b0) and self.b0 != 0.0):
            raise ValueError(f"b0 must be a finite nonzero number, got {b0!r}")
        self.u_max = float(u_max) if math.isinf(u_max) else positive(u_max, "u_max")
        beta = math.exp(-positive(omega_o, "omega_o") * t)
        self.gain = np.array([1.0 - beta**3, 1.5 / t * (1.0 - beta) ** 2 * (1.0 + beta), (1.0 - beta) ** 3 / t**2])
        self.phi = np.array([[1.0, t, t * t / 2.0], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
        self.gamma = self.b0 * np.array([t * t / 2.0, t, 0.0])
        self.xp = np.zeros((n, 3))

    def reset(self) -> None:
        """Zero the observer."""
        self.xp[:] = 0.0

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """The limited outputs (n,) for the measured outputs y (n,) and references (n,)."""
        x = self.xp + self.gain[None, :] * (np.asarray(y, dtype=float) - self.xp[:, 0])[:, None]
        u = np.clip((self.kp * (np.asarray(ref, dtype=float) - x[:, 0]) - self.kd * x[:, 1] - x[:, 2]) / self.b0,
                    -self.u_max, self.u_max)
        self.xp = x @ self.phi.T + u[:, None] * self.gamma[None, :]
        return u
