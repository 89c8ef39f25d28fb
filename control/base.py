"""The controller interface and the per-channel linear design model.

A controller maps the AHRS measurement and the set-point to the three body torques
(u_roll, u_pitch, u_yaw) [N m]; `TorqueCommander` puts it through the mixer of
eq. (5-8) for the loop.  Designs work per channel on (rate, angle) with the
angular-acceleration command as input (conventions.md, "Units of the design input"),
and the torques follow from the rate rows of B.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from quad3dof.twin.gamma import Gamma
from quad3dof.twin.mixer import Mixer

CHANNELS = ("roll", "pitch", "yaw")


class TorqueMapped:
    """A controller that commands accelerations and turns them into torques through a (3, 3)
    map (`_to_torque`, set by the controller)."""

    _to_torque: np.ndarray

    @property
    def to_torque(self) -> np.ndarray:
        """(3, 3) map from accelerations [rad/s^2] to torques [N m] (a copy)."""
        return np.array(self._to_torque)


class Controller(Protocol):
    """reset(); step(y, ref) -> torques."""

    def reset(self) -> None:
        """Clear integrators and filters."""

    def step(self, y: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Torques (3,) [N m] from the measurement (6,) [rad, rad/s] and set-point (3,) [rad]."""


@dataclasses.dataclass(frozen=True)
class ChannelModel:
    """One attitude channel, x = (rate, angle), input = angular acceleration [rad/s^2].

    Attributes:
        a: (2, 2) state matrix: [[-c/I, m g h / I], [1, 0]].
        b: (2, 1) input matrix: [[1], [0]] (unit input gain).
    """

    a: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        a = np.asarray(self.a, dtype=float)
        b = np.asarray(self.b, dtype=float).reshape(-1, 1)
        if a.shape != (2, 2) or not np.all(np.isfinite(a)):
            raise ValueError(f"ChannelModel.a must be a finite (2, 2) matrix, got {a.tolist()}")
        if b.shape != (2, 1) or not np.all(np.isfinite(b)):
            raise ValueError(f"ChannelModel.b must be a finite (2, 1) matrix, got {b.tolist()}")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)


def channel_models(gamma: Gamma, mgh_nm=(0.0, 0.0),
                   damping=(0.0, 0.0, 0.0)) -> tuple[ChannelModel, ChannelModel, ChannelModel]:
    """Per-channel design models (roll, pitch, yaw) with unit input gain.

    The pendulum and damping terms are scaled by the channel's own inverse inertia
    (G3, G8, G11); the small cross terms through G4 are left to the MIMO design.
    """
    inv = (gamma.G3, gamma.G8, gamma.G11)
    grav = (mgh_nm[0], mgh_nm[1], 0.0)
    roll, pitch, yaw = (ChannelModel(a=np.array([[-damping[i] * inv[i], grav[i] * inv[i]], [1.0, 0.0]]),
                                     b=np.array([[1.0], [0.0]])) for i in range(3))
    return roll, pitch, yaw


def acceleration_to_torque(gamma: Gamma) -> np.ndarray:
    """(3, 3) map from channel accelerations (a_roll, a_pitch, a_yaw) [rad/s^2] to (L, M, N) [N m].

    [L, N] = inv([[G3, G4], [G4, G11]]) [a_roll, a_yaw], M = a_pitch / G8 (conventions.md).
    """
    return np.linalg.inv(gamma.input_matrix)


class TorqueCommander:
    """Closes the loop: a torque controller followed by the mixer.

    Args:
        controller: the torque controller.
        mixer: eq. (5-8).
    """

    def __init__(self, controller: Controller, mixer: Mixer) -> None:
        self.controller = controller
        self.mixer = mixer

    def reset(self) -> None:
        """Reset the controller."""
        self.controller.reset()

    def command(self, k: int, y: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torques from the controller, rotor speeds [rpm] from eq. (5-8)."""
        u = self.controller.step(y, ref)
        return self.mixer.omega_rpm(u), u
