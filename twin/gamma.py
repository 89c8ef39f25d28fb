"""The corrected Gamma model of the paper (eq. 1-4 as fixed in conventions.md).

Two named parameter sets are never mixed: `TABLE10` (the paper's identified values) and
whatever `Gamma.from_inertia` computes from an inertia tensor (Table 1 physics, or a
MuJoCo variant through `twin.linear.mujoco_inertia`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quad3dof.twin import kinematics

GAMMA_NAMES = tuple(f"G{i}" for i in range(1, 12))


@dataclasses.dataclass(frozen=True)
class Gamma:
    """The eleven Gamma parameters.

    Units: G1, G2, G6, G7, G10 [-]; G3, G4, G8, G11 [1/(kg m^2)]; G5, G9 [-] (rotor inertia
    ratios, multiplied by a body rate [rad/s] and the residual rotor speed [rad/s]).
    """

    G1: float
    G2: float
    G3: float
    G4: float
    G5: float
    G6: float
    G7: float
    G8: float
    G9: float
    G10: float
    G11: float

    def __post_init__(self) -> None:
        for name in GAMMA_NAMES:
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"Gamma.{name} must be a finite number, got {v!r}")
        for name in ("G3", "G8", "G11"):
            if getattr(self, name) <= 0:
                raise ValueError(f"Gamma.{name} (an inverse inertia) must be > 0, got {getattr(self, name)}")

    @classmethod
    def from_inertia(cls, tensor_kgm2, rotor_inertia_kgm2: float) -> Gamma:
        """Gamma of a rigid body from its inertia tensor about the pivot, body axes.

        Args:
            tensor_kgm2: (3, 3) inertia tensor; its xz entry is -Ixz [kg m^2].
            rotor_inertia_kgm2: spin inertia of one rotor [kg m^2].
        """
        t = np.asarray(tensor_kgm2, dtype=float)
        if t.shape != (3, 3) or not np.all(np.isfinite(t)) or np.any(np.linalg.eigvalsh((t + t.T) / 2) <= 0):
            raise ValueError(f"tensor_kgm2 must be a positive-definite (3, 3) inertia, got {t.tolist()}")
        ixx, iyy, izz, ixz = t[0, 0], t[1, 1], t[2, 2], -t[0, 2]
        g = ixx * izz - ixz**2
        ir = float(rotor_inertia_kgm2)
        return cls(
            G1=ixz * (ixx - iyy + izz) / g, G2=(izz * (izz - iyy) + ixz**2) / g, G3=izz / g, G4=ixz / g,
            G5=ir / ixx, G6=(izz - ixx) / iyy, G7=ixz / iyy, G8=1.0 / iyy, G9=ir / iyy,
            G10=(ixx * (ixx - iyy) + ixz**2) / g, G11=ixx / g)

    def as_dict(self) -> dict[str, float]:
        """Name -> value."""
        return {n: float(getattr(self, n)) for n in GAMMA_NAMES}

    @property
    def input_matrix(self) -> np.ndarray:
        """Rate rows of B, eq. (18): d(p, q, r)/dt per torque (L, M, N), (3, 3) [1/(kg m^2)]."""
        return np.array([[self.G3, 0.0, self.G4], [0.0, self.G8, 0.0], [self.G4, 0.0, self.G11]])


#: Table 10 (= Table 11) of the paper: the authors' identified Gamma.  Note G5 < 0 and the
#: tiny G2, G6, G10 do not follow from Table 1's inertia (see README).
TABLE10 = Gamma(G1=4.9895e-6, G2=0.0029, G3=42.1805, G4=0.0002, G5=-0.0023, G6=2.5294,
                G7=0.0002, G8=18.46, G9=0.0022, G10=-1.4456e-5, G11=24.4570)

#: Table 1 of the paper: inertia about the pivot [kg m^2] and rotor inertia.
TABLE1_INERTIA = np.array([[0.02839, 0.0, -6.87e-7], [0.0, 0.03066, 0.0], [-6.87e-7, 0.0, 0.0439]])
TABLE1_ROTOR_INERTIA = 4.4398e-5


def rates_dot(gamma: Gamma, pqr, torque_nm, omega_r_rad_s: float) -> np.ndarray:
    """Body angular acceleration of the corrected Gamma model.

    p' = G1 p q - G2 q r + G3 L + G4 N + G5 q O_r
    q' = G6 p r - G7 (p^2 - r^2) + G8 M - G9 p O_r
    r' = G10 p q - G1 q r + G4 L + G11 N

    The gyroscopic terms follow from the spin directions (conventions.md): rotors 1, 3
    spin up (-z_B), so the rotor momentum is -I_r O_r z_B and its gyroscopic torque is
    I_r O_r (q, -p, 0).  (The Gamma model drops its r' share, G4 I_r O_r q, and the rotor
    acceleration reaction; both are below 1e-4 of the control terms.)

    Args:
        gamma: parameters.
        pqr: body rates (3,) [rad/s].
        torque_nm: body torques L, M, N including disturbances (3,) [N m].
        omega_r_rad_s: residual rotor speed O1 - O2 + O3 - O4 [rad/s].

    Returns:
        (3,) [rad/s^2].
    """
    p, q, r = pqr
    L, M, N = torque_nm
    g = gamma
    return np.array([
        g.G1 * p * q - g.G2 * q * r + g.G3 * L + g.G4 * N + g.G5 * q * omega_r_rad_s,
        g.G6 * p * r - g.G7 * (p * p - r * r) + g.G8 * M - g.G9 * p * omega_r_rad_s,
        g.G10 * p * q - g.G1 * q * r + g.G4 * L + g.G11 * N,
    ])


def gravity_torque(mgh_nm: float, phi: float, theta: float) -> np.ndarray:
    """Torque of a CG a distance h above the pivot, m g h (sin phi cos theta, sin theta, 0) [N m]."""
    return mgh_nm * np.array([math.sin(phi) * math.cos(theta), math.sin(theta), 0.0])


@dataclasses.dataclass(frozen=True)
class GammaModel:
    """The corrected Gamma model as an ODE on (phi, theta, psi, p, q, r).

    Attributes:
        gamma: the Gamma parameters.
        mgh_nm: pendulum moment of a CG above the pivot, m g h [N m] (0: CG at the pivot).
    """

    gamma: Gamma
    mgh_nm: float = 0.0

    def rhs(self, x, torque_nm, omega_r_rad_s: float) -> np.ndarray:
        """State derivative (6,): Euler rates then body accelerations."""
        phi, theta = x[0], x[1]
        pqr = x[3:6]
        tau = np.asarray(torque_nm, dtype=float) + gravity_torque(self.mgh_nm, phi, theta)
        return np.concatenate([kinematics.euler_rates(phi, theta, *pqr),
                               rates_dot(self.gamma, pqr, tau, omega_r_rad_s)])
