"""The mixer of eq. (5-8): body torques -> rotor speeds, and rotor speeds -> torques."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quad3dof.twin.model import RotorConstants
from quad3dof.twin.units import RPM_PER_RAD_S


@dataclasses.dataclass(frozen=True)
class Mixer:
    """Eq. (5-8) with the rig's spin directions and speed range.

    Attributes:
        rotors: rotor constants (b, d, d_cg, spin, speed range).
        omega_mean_rpm: hover speed Om [rpm]; defaults to the rotors' mean speed.
    """

    rotors: RotorConstants
    omega_mean_rpm: float | None = None
    _matrix: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _hover2: float = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if tuple(self.rotors.spin) != (1, -1, 1, -1):
            raise ValueError(f"Mixer: eq. (5-8) needs rotors 1, 3 CCW and 2, 4 CW, got spin {self.rotors.spin}")
        if self.omega_mean_rpm is not None and not self.omega_mean_rpm > 0:
            raise ValueError(f"Mixer.omega_mean_rpm must be > 0, got {self.omega_mean_rpm}")
        r = self.rotors
        a, c = 1.0 / (2.0 * r.b * r.d_cg), 1.0 / (4.0 * r.d)
        matrix = np.array([[0.0, a, c], [a, 0.0, -c], [0.0, -a, c], [-a, 0.0, -c]])
        matrix.flags.writeable = False
        object.__setattr__(self, "_matrix", matrix)
        object.__setattr__(self, "_hover2", (self.hover_rpm / RPM_PER_RAD_S) ** 2)

    @property
    def hover_rpm(self) -> float:
        """Hover speed Om [rpm]."""
        return self.rotors.omega_mean_rpm if self.omega_mean_rpm is None else float(self.omega_mean_rpm)

    @property
    def matrix(self) -> np.ndarray:
        """(4, 3) map from torques (L, M, N) [N m] to Omega_i^2 - Om^2 [rad^2/s^2] (read-only)."""
        return self._matrix

    @property
    def torque_matrix(self) -> np.ndarray:
        """(3, 4) map from Omega_i^2 [rad^2/s^2] to torques (L, M, N) [N m]."""
        r = self.rotors
        bl = r.b * r.d_cg
        return np.array([[0.0, bl, 0.0, -bl], [bl, 0.0, -bl, 0.0], [r.d, -r.d, r.d, -r.d]])

    def omega_rpm(self, torque_nm) -> np.ndarray:
        """Unclipped rotor speed commands [rpm] for torques (3,) [N m]; negative squares give 0."""
        if type(torque_nm) is not np.ndarray or torque_nm.ndim != 1:
            return np.sqrt(np.maximum(self._hover2 + self._matrix @ torque_nm, 0.0)) * RPM_PER_RAD_S
        # per tick: 4 Python floats are cheaper than numpy (and ndarray.dot than @, the same
        # BLAS call); math.sqrt and np.sqrt are both correctly rounded, and the test keeps
        # np.maximum's NaN (v != v) and -0.0 (v >= 0)
        h2, sqrt = self._hover2, math.sqrt
        m0, m1, m2, m3 = self._matrix.dot(torque_nm).tolist()
        v0, v1, v2, v3 = h2 + m0, h2 + m1, h2 + m2, h2 + m3
        return np.array([sqrt(v0 if v0 >= 0.0 or v0 != v0 else 0.0) * RPM_PER_RAD_S,
                         sqrt(v1 if v1 >= 0.0 or v1 != v1 else 0.0) * RPM_PER_RAD_S,
                         sqrt(v2 if v2 >= 0.0 or v2 != v2 else 0.0) * RPM_PER_RAD_S,
                         sqrt(v3 if v3 >= 0.0 or v3 != v3 else 0.0) * RPM_PER_RAD_S])

    def clip_rpm(self, omega_rpm) -> np.ndarray:
        """Clip speeds to the ESC range [rpm]."""
        return np.clip(omega_rpm, self.rotors.omega_min_rpm, self.rotors.omega_max_rpm)

    def torques(self, omega_rpm) -> np.ndarray:
        """Body torques (3,) [N m] produced by rotor speeds (4,) [rpm]."""
        om = np.asarray(omega_rpm, dtype=float) / RPM_PER_RAD_S
        return self.torque_matrix @ (om * om)
