"""Set-points and disturbances as data, evaluated once into per-tick arrays."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

SETPOINT_TYPES = ("constant", "square")


def _finite(values, n: int, what: str) -> tuple[float, ...]:
    vals = tuple(float(v) for v in values)
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what} must be {n} finite numbers, got {values!r}")
    return vals


@dataclasses.dataclass(frozen=True)
class Setpoint:
    """Attitude set-point: a constant, or a square wave about it.

    Attributes:
        type: "constant" or "square".
        attitude_deg: constant part (roll, pitch, yaw) [deg].
        amplitude_deg: square-wave amplitude per axis [deg].
        frequency_hz: square-wave frequency [Hz].
        start_s: time at which the square wave starts [s]; before it, the constant part.
    """

    type: str = "constant"
    attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    amplitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequency_hz: float = 0.0
    start_s: float = 0.0

    def __post_init__(self) -> None:
        if self.type not in SETPOINT_TYPES:
            raise ValueError(f"Setpoint.type must be one of {SETPOINT_TYPES}, got {self.type!r}")
        object.__setattr__(self, "attitude_deg", _finite(self.attitude_deg, 3, "Setpoint.attitude_deg"))
        object.__setattr__(self, "amplitude_deg", _finite(self.amplitude_deg, 3, "Setpoint.amplitude_deg"))
        if self.type == "square" and not (math.isfinite(self.frequency_hz) and self.frequency_hz > 0):
            raise ValueError(f"Setpoint.frequency_hz must be > 0 for a square wave, got {self.frequency_hz!r}")
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise ValueError(f"Setpoint.start_s must be >= 0, got {self.start_s!r}")

    def evaluate_rad(self, t_s: np.ndarray) -> np.ndarray:
        """Set-points (n, 3) [rad] at times t_s (n,) [s]."""
        ref = np.tile(np.radians(self.attitude_deg), (len(t_s), 1))
        if self.type == "square":
            tau = t_s - self.start_s
            phase = np.floor(2.0 * self.frequency_hz * np.maximum(tau, 0.0))
            sign = np.where(phase % 2 == 0, 1.0, -1.0) * (tau >= 0)
            ref += sign[:, None] * np.radians(self.amplitude_deg)[None, :]
        return ref


@dataclasses.dataclass(frozen=True)
class RotorSpeedStep:
    """A change of the rotor speed commands, eq. (29), added before the ESC clipping.

    Attributes:
        start_s: start [s] (exclusive, as eq. 29's 20 < t < 60).
        end_s: end [s] (exclusive).
        delta_rpm: change per rotor (4,) [rpm].
    """

    start_s: float
    end_s: float
    delta_rpm: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta_rpm", _finite(self.delta_rpm, 4, "RotorSpeedStep.delta_rpm"))
        if not (0 <= self.start_s < self.end_s):
            raise ValueError(f"RotorSpeedStep needs 0 <= start_s < end_s, got {self.start_s}, {self.end_s}")


@dataclasses.dataclass(frozen=True)
class TorquePulse:
    """A body-frame torque disturbance (d_roll, d_pitch, d_yaw of eq. 1-3).

    Attributes:
        start_s: start [s] (inclusive).
        end_s: end [s] (exclusive).
        torque_nm: (L, M, N) [N m].
    """

    start_s: float
    end_s: float
    torque_nm: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque_nm", _finite(self.torque_nm, 3, "TorquePulse.torque_nm"))
        if not (0 <= self.start_s < self.end_s):
            raise ValueError(f"TorquePulse needs 0 <= start_s < end_s, got {self.start_s}, {self.end_s}")


def rotor_disturbance_rpm(steps, t_s: np.ndarray) -> np.ndarray:
    """Sum of rotor-speed steps, (n, 4) [rpm]."""
    out = np.zeros((len(t_s), 4))
    for s in steps:
        out[(t_s > s.start_s) & (t_s < s.end_s)] += s.delta_rpm
    return out


def torque_disturbance_nm(pulses, t_s: np.ndarray) -> np.ndarray:
    """Sum of torque pulses, (n, 3) [N m]."""
    out = np.zeros((len(t_s), 3))
    for s in pulses:
        out[(t_s >= s.start_s) & (t_s < s.end_s)] += s.torque_nm
    return out
