"""The rig's forward kinematics at given gimbal angles: the world pose of its bodies when the
gimbal joints read (phi, theta, psi) and every other joint is at 0, vectorized over rows.

A recording draws a logged attitude with it (the rig's ghost), where no MuJoCo state exists;
the rotations are SciPy's (`scipy.spatial.transform.Rotation`), the tree and the joints the
compiled model's.  tests/test_compare_recording.py holds it against `mj_kinematics`.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from quad3dof.twin.units import wxyz_to_xyzw
from quad3dof.twin.variants import AXES


def rig_poses(m: mujoco.MjModel, attitude_rad: np.ndarray, bodies: Sequence[str]) -> np.ndarray:
    """World poses of bodies with the gimbal joints at the Euler angles and every other joint at 0.

    Args:
        m: the compiled rig.
        attitude_rad: (phi, theta, psi) (n, 3) [rad]; an axis whose joint the model lacks
            (locked) is ignored.
        bodies: the body names.

    Returns:
        (n, len(bodies), 7): position xyz [m] and quaternion xyzw per row and body.
    """
    att = np.asarray(attitude_rad, dtype=float)
    n = len(att)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
    need: set[int] = set()
    for b in ids:
        while b > 0 and b not in need:
            need.add(b)
            b = int(m.body_parentid[b])
    rot = {0: Rotation.identity(n)}
    pos = {0: np.zeros((n, 3))}
    for b in sorted(need):  # a parent's id is below its children's
        parent = int(m.body_parentid[b])
        r = rot[parent] * Rotation.from_quat(wxyz_to_xyzw(m.body_quat[b]))
        x = pos[parent] + rot[parent].apply(m.body_pos[b])
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            if name not in AXES or m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                continue  # rotors at 0
            turn = Rotation.from_rotvec(att[:, AXES.index(name), None] * m.jnt_axis[j])
            if np.any(m.jnt_pos[j]):  # the hinge turns about its anchor
                x = x + r.apply(m.jnt_pos[j] - turn.apply(m.jnt_pos[j]))
            r = r * turn
        rot[b], pos[b] = r, x
    return np.stack([np.concatenate([pos[b], rot[b].as_quat()], axis=1) for b in ids], axis=1)
