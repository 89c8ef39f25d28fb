"""The one mapping between MuJoCo's state and the paper's attitude variables.

The gimbal joints are the ZYX Euler angles (twin/model.py), and their velocities are the
Euler-angle rates; body rates follow from the inverse of eq. (9).  Locked axes read 0.
"""

from __future__ import annotations

import mujoco
import numpy as np

from quad3dof.twin import kinematics
from quad3dof.twin.model import AXES, Rig


def attitude(rig: Rig, data: mujoco.MjData) -> np.ndarray:
    """(phi, theta, psi, p, q, r) [rad, rad/s] of the rig's body in the paper's frames."""
    qpos, qvel = data.qpos.tolist(), data.qvel.tolist()  # Python floats: cheaper per tick than numpy scalars
    e = [0.0, 0.0, 0.0]
    de = [0.0, 0.0, 0.0]
    for i, a in enumerate(rig.qpos_adr):
        if a >= 0:
            e[i] = qpos[a]
            de[i] = qvel[rig.dof_adr[i]]
    p, q, r = kinematics.body_rates_scalar(e[0], e[1], de[0], de[1], de[2])
    return np.array([e[0], e[1], e[2], p, q, r])


def set_attitude(rig: Rig, data: mujoco.MjData, euler_rad, body_rates_rad_s=(0.0, 0.0, 0.0)) -> None:
    """Set the gimbal joints from Euler angles and body rates (locked axes must be 0).

    Raises:
        ValueError: a non-zero angle or rate asked of a locked axis.
    """
    phi, theta, _ = (float(v) for v in euler_rad)
    rates = kinematics.euler_rates(phi, theta, *(float(v) for v in body_rates_rad_s))
    for i, axis in enumerate(AXES):
        a = rig.qpos_adr[i]
        if a < 0:
            if abs(euler_rad[i]) > 0 or abs(rates[i]) > 1e-12:
                raise ValueError(f"axis {axis} is locked in this variant; its angle and rate must be 0")
            continue
        data.qpos[a] = euler_rad[i]
        data.qvel[rig.dof_adr[i]] = rates[i]
