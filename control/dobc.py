"""DOBC: a disturbance observer around a nominal PID inner loop (PID-DOBC of the rig).

The nominal plant of each axis is rate' = a (unit input gain).  The observer compares
the measured angular acceleration with the command that was applied and low-passes the
difference through a first-order Q-filter of bandwidth omega_q:
d_hat += alpha ((rate - rate_prev) / T - a_prev - d_hat); the command is
a = a_pid - d_hat.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quad3dof.control.linalg import positive
from quad3dof.control.base import TorqueMapped
from quad3dof.control.pid import Pid, PidGains


@dataclasses.dataclass(frozen=True)
class DobcGains:
    """Attributes:
        pid: the nominal inner loop.
        omega_q: Q-filter bandwidth [rad/s].
    """

    pid: PidGains
    omega_q: float = 10.0

    def __post_init__(self) -> None:
        positive(self.omega_q, "DobcGains.omega_q")


class Dobc(TorqueMapped):
    """PID plus disturbance observer at a fixed period.

    Args:
        gains: inner PID and Q-filter.
        to_torque: (3, 3) map from accelerations to torques.
        period_s: controller period [s].
        observed: per axis (roll, pitch, yaw), whether the observer runs (False on an axis the
            rig locks: its estimate stays 0 and the axis is the plain PID).
    """

    def __init__(self, gains: DobcGains, to_torque, period_s: float,
                 observed: tuple[bool, bool, bool] = (True, True, True)) -> None:
        self.gains = gains
        # an axis the rig locks has no acceleration to observe: its estimate would integrate the
        # command it cannot see act (and the noise) into the rotor limits, so it stays 0 there
        self.observed = tuple(bool(o) for o in observed)
        self._pid = Pid(gains.pid, np.eye(3), period_s)
        self._to_torque = np.asarray(to_torque, dtype=float)
        self.period_s = positive(period_s, "period_s")
        self._alpha = self.period_s * gains.omega_q / (1.0 + self.period_s * gains.omega_q)
        # per-tick work on 3 axes is cheaper on Python floats than in numpy; each axis's
        # arithmetic is the numpy expression's, in the same order
        self._d = [0.0, 0.0, 0.0]
        self._prev_rate: list[float] | None = None
        self._prev_a = [0.0, 0.0, 0.0]

    @property
    def inner(self) -> Pid:
        """The inner PID (identity map: it commands accelerations)."""
        return self._pid

    @property
    def q_alpha(self) -> float:
        """The Q-filter's step per tick, T w_q / (1 + T w_q) [-]."""
        return self._alpha

    def reset(self) -> None:
        """Zero the PID and the observer."""
        self._pid.reset()
        self._d = [0.0, 0.0, 0.0]
        self._prev_rate = None
        self._prev_a = [0.0, 0.0, 0.0]

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m]."""
        rate = y[3:].tolist()
        d, prev = self._d, self._prev_rate
        if prev is not None:
            dt, alpha, prev_a = self.period_s, self._alpha, self._prev_a
            measured = [(rate[i] - prev[i]) / dt for i in range(3)]
            obs = self.observed
            d = self._d = [d[i] + alpha * (measured[i] - prev_a[i] - d[i]) if obs[i] else d[i] for i in range(3)]
        self._prev_rate = rate
        pid = self._pid.step(y, ref).tolist()  # (through the identity, as the PID's own torques)
        a = [pid[i] - d[i] for i in range(3)]
        u = self.gains.pid.u_max
        if u is not None:
            lo = -u
            a = [lo if v < lo else u if v > u else v for v in a]  # np.clip, NaN kept
        self._prev_a = a
        return self._to_torque.dot(np.array(a))
