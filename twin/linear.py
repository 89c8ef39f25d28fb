"""Inertia, Gamma and the linear model (eq. 16-18) of a rig variant.

`analytic` builds A, B from a Gamma set (plus the rig's pendulum and viscous terms);
`linearized` differentiates MuJoCo itself (mjd_transitionFD) at hover.  The two must
agree; tests/test_linear.py holds them to 1%.

`gravity_moments` reads the frame's CG vector and the pitch ring's CG as gravity moments (the
tuner's compiled loop turns them into torques at any attitude).

State order is the paper's: x = (p, phi, q, theta, r, psi); inputs u = (L, M, N) [N m].
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from quad3dof.twin.gamma import Gamma
from quad3dof.twin.loop import RunPlan, initial_data
from quad3dof.twin.mixer import Mixer
from quad3dof.twin.model import Rig, body_damping_nms
from quad3dof.twin.units import RPM_PER_RAD_S

STATE_NAMES = ("p", "phi", "q", "theta", "r", "psi")
RATE_ROWS = (0, 2, 4)
ANGLE_ROWS = (1, 3, 5)


@dataclasses.dataclass(frozen=True)
class HoverPhysics:
    """What the linear model needs of a variant, read from MuJoCo at zero attitude.

    Attributes:
        inertia: (3, 3) effective inertia tensor about the pivot in body axes, rings
            included (their share at zero attitude) [kg m^2].  Locked axes: NaN rows.
        mgh_nm: pendulum moments (roll, pitch) of the moving mass above the pivot [N m].
        damping: viscous damping about each axis (roll, pitch, yaw): the joint's and the body
            damper's about it (the same axis at zero attitude) [N m s/rad].
        rotor_inertia: I_rotor [kg m^2].
    """

    inertia: np.ndarray
    mgh_nm: tuple[float, float]
    damping: tuple[float, float, float]
    rotor_inertia: float


def hover_physics(rig: Rig) -> HoverPhysics:
    """Read inertia, pendulum moments and damping of a variant at zero attitude."""
    model = rig.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    inertia = np.full((3, 3), np.nan)
    free = [i for i in range(3) if rig.dof_adr[i] >= 0]
    for i in free:
        for j in free:
            inertia[i, j] = full[rig.dof_adr[i], rig.dof_adr[j]]
    g = -float(model.opt.gravity[2])
    pivot = data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "pivot")]
    mgh = []
    for body in ("quad", "pitch_ring"):  # what the roll and the pitch joint carry
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        mgh.append(float(model.body_subtreemass[bid] * g * (data.subtree_com[bid][2] - pivot[2])))
    # at zero attitude the body axes are the hinges': the body dampers add to the joints' damping
    body_c = body_damping_nms(model)
    roll_d, pitch_d, yaw_d = (float(model.dof_damping[a]) + float(body_c[i]) if a >= 0 else 0.0
                              for i, a in enumerate(rig.dof_adr))
    return HoverPhysics(inertia=inertia, mgh_nm=(mgh[0], mgh[1]), damping=(roll_d, pitch_d, yaw_d),
                        rotor_inertia=rig.rotors.inertia)


def rig_gamma(rig: Rig) -> Gamma:
    """Gamma of a variant from its MuJoCo inertia (all three axes must be free)."""
    hp = hover_physics(rig)
    if np.isnan(hp.inertia).any():
        raise ValueError(f"rig_gamma needs all axes free; variant {rig.variant!r} has {rig.free}")
    return Gamma.from_inertia(hp.inertia, hp.rotor_inertia)


def analytic(gamma: Gamma, mgh_nm=(0.0, 0.0), damping=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """A (6, 6) and B (6, 3) of eq. (16-18), plus the pendulum and damping terms.

    The rate rows of B are [[G3, 0, G4], [0, G8, 0], [G4, 0, G11]]; gravity adds
    m g h (phi, theta, 0) and damping -c (p, q, r) to the torques.
    """
    ginv = gamma.input_matrix
    a = np.zeros((6, 6))
    b = np.zeros((6, 3))
    grav = np.diag([mgh_nm[0], mgh_nm[1], 0.0])
    damp = -np.diag(damping)
    for i, ri in enumerate(RATE_ROWS):
        a[ANGLE_ROWS[i], ri] = 1.0
        b[ri] = ginv[i]
        for j in range(3):
            a[ri, ANGLE_ROWS[j]] = (ginv @ grav)[i, j]
            a[ri, RATE_ROWS[j]] = (ginv @ damp)[i, j]
    return a, b


def linearized(rig: Rig, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """A (6, 6), B (6, 3) by finite differences of MuJoCo (mjd_transitionFD) at hover.

    B is taken with respect to the body torques (L, M, N) through the mixer's Jacobian
    at hover; with a motor lag, the thrust enters through the actuator states, so the
    columns of A over those states are used (the lag itself is a separate block).
    Locked axes give zero rows and columns.  Joint friction (Coulomb) is left out.
    """
    model = rig.model
    mixer = Mixer(rig.rotors)
    data = initial_data(rig, RunPlan(duration_s=1.0), mixer.hover_rpm)
    nx = 2 * model.nv + model.na
    ad = np.zeros((nx, nx))
    bd = np.zeros((nx, model.nu))
    # Coulomb friction (frictionloss) is a constraint that absorbs small perturbations:
    # it is not differentiable, so it is switched off while differentiating.
    flags = model.opt.disableflags
    model.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    try:
        mujoco.mjd_transitionFD(model, data, eps, True, ad, bd, None, None)
    finally:
        model.opt.disableflags = flags
    dt = model.opt.timestep
    # d ctrl_i / du: the thrust actuators' ctrl is (W / W0)^n (the drag's (W / W0)^n_d), so d ctrl /
    # d W^2 = (n / 2) W^(n - 2) / W0^n at hover, and W^2 = Om^2 + mixer.matrix u
    r = rig.rotors
    w_h = mixer.hover_rpm / RPM_PER_RAD_S

    def dctrl_du(n: float) -> np.ndarray:  # d (W / W0)^n / du through W^2 = Om^2 + mixer.matrix u
        return 0.5 * n * w_h ** (n - 2.0) / r.ref_speed_rad_s ** n * mixer.matrix

    acts = (rig.thrust_act, rig.drag_act)
    if model.na:
        per = [ad[:, [2 * model.nv + model.actuator_actadr[a] for a in group]] for group in acts]
    else:
        per = [bd[:, list(group)] for group in acts]
    dv_du = per[0] @ dctrl_du(r.thrust_exponent) + per[1] @ dctrl_du(r.drag_exponent)
    a = np.zeros((6, 6))
    b = np.zeros((6, 3))
    nv = model.nv
    for i, dof_i in enumerate(rig.dof_adr):
        if dof_i < 0:
            continue
        vrow = nv + dof_i
        b[RATE_ROWS[i]] = dv_du[vrow] / dt
        a[ANGLE_ROWS[i], RATE_ROWS[i]] = 1.0
        for j, dof_j in enumerate(rig.dof_adr):
            if dof_j < 0:
                continue
            a[RATE_ROWS[i], ANGLE_ROWS[j]] = ad[vrow, dof_j] / dt
            a[RATE_ROWS[i], RATE_ROWS[j]] = (ad[vrow, nv + dof_j] - (i == j)) / dt
    return a, b


@dataclasses.dataclass(frozen=True)
class GravityMoments:
    """The gravity moments of a variant's moving bodies, read from MuJoCo at zero attitude.

    Attributes:
        frame_nm: m g c of everything the roll joint turns (the frame, its rotors, any added
            mass), with c its CG from the pivot in the body frame (x forward, y right, z down;
            a CG above the pivot has c_z < 0) [N m], (3,).
        pitch_ring_nm: m g (c_x, c_z) of the pitch ring alone, with c its CG from the pivot in
            the ring's frame [N m], (2,).  Its c_y only loads the bearings.
    """

    frame_nm: tuple[float, float, float]
    pitch_ring_nm: tuple[float, float]


def gravity_moments(rig: Rig) -> GravityMoments:
    """The frame's and the pitch ring's gravity moments of a variant (at zero attitude the
    body frame and the ring's frame are the base's: x forward, y right, z down)."""
    model = rig.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    g = -float(model.opt.gravity[2])
    pivot = data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "pivot")]
    quad = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "quad")
    ring = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pitch_ring")
    frame = model.body_subtreemass[quad] * g * (data.xmat[quad].reshape(3, 3).T @ (data.subtree_com[quad] - pivot))
    ring_c = model.body_mass[ring] * g * (data.xmat[ring].reshape(3, 3).T @ (data.xipos[ring] - pivot))
    return GravityMoments(frame_nm=(float(frame[0]), float(frame[1]), float(frame[2])),
                          pitch_ring_nm=(float(ring_c[0]), float(ring_c[2])))
