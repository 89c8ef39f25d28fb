"""AHRS model: what the controller and the logs see of the true attitude.

Defaults: Gaussian white noise of 0.05 deg on angles and 0.3 deg/s on rates, no bias.
These are the noise levels of the synthetic sample logs (shared/logs/sample/truth.json)
and of the same order as the UM7's quantisation and jitter on the real rig
(rig-data/README.md); the rig's rate bias (typically within +-3 deg/s, different at each
power-up) is a per-scenario setting.  Yaw is wrapped to [-180, 180) deg like the UM7.
The UM7 streams Euler-angle rates, not body rates (rig-data README fact 2): set
``rates = "euler"`` to emulate it; the default ``"body"`` is the paper's measurement (15).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quad3dof.twin.units import DEG_PER_RAD

RATE_KINDS = ("body", "euler")


@dataclasses.dataclass(frozen=True)
class AhrsConfig:
    """AHRS noise and convention.

    Attributes:
        angle_noise_deg: standard deviation of angle noise [deg].
        rate_noise_dps: standard deviation of rate noise [deg/s].
        rate_bias_dps: constant rate bias per axis (roll, pitch, yaw) [deg/s].
        rates: "body" (p, q, r) or "euler" (Euler-angle rates, as the UM7 streams).
    """

    angle_noise_deg: float = 0.05
    rate_noise_dps: float = 0.3
    rate_bias_dps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rates: str = "body"

    def __post_init__(self) -> None:
        for name in ("angle_noise_deg", "rate_noise_dps"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"AhrsConfig.{name} must be a finite number >= 0, got {v!r}")
        if len(self.rate_bias_dps) != 3 or not all(math.isfinite(float(v)) for v in self.rate_bias_dps):
            raise ValueError(f"AhrsConfig.rate_bias_dps must be 3 finite numbers, got {self.rate_bias_dps!r}")
        if self.rates not in RATE_KINDS:
            raise ValueError(f"AhrsConfig.rates must be one of {RATE_KINDS}, got {self.rates!r}")

    @classmethod
    def noiseless(cls) -> AhrsConfig:
        """An ideal AHRS: no noise, no bias."""
        return cls(angle_noise_deg=0.0, rate_noise_dps=0.0)

    def noise(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Noise plus bias for n samples, (n, 6) [rad, rad/s], ordered phi theta psi p q r."""
        out = np.empty((n, 6))
        out[:, :3] = rng.standard_normal((n, 3)) * (self.angle_noise_deg / DEG_PER_RAD)
        out[:, 3:] = rng.standard_normal((n, 3)) * (self.rate_noise_dps / DEG_PER_RAD)
        out[:, 3:] += np.asarray(self.rate_bias_dps, dtype=float) / DEG_PER_RAD
        return out

