"""MuJoCo's rigid body against Euler's equations with rotor momentum (independent oracle)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quad3dof.twin import gamma, state
from quad3dof.twin.mixer import Mixer

from support import rig

# Table 1 and conventions.md, typed in here independently of the MJCF
IXX, IYY, IZZ, IXZ = 0.02839, 0.03066, 0.0439, 6.87e-7
I_ROTOR, B, D, DCG = 4.4398e-5, 3.13e-5, 3.2e-6, 0.2
TENSOR = np.array([[IXX, 0, -IXZ], [0, IYY, 0], [-IXZ, 0, IZZ]])


def _set(r, data, euler, pqr, omega_rad_s):
    state.set_attitude(r, data, euler, pqr)
    for i in range(4):
        data.qvel[r.rotor_dof_adr[i]] = omega_rad_s[i]
        data.ctrl[r.thrust_act[i]] = r.rotors.ctrl(omega_rad_s[i])  # the MJCF's curve: thrust = B Omega^2 here
        data.ctrl[r.drag_act[i]] = r.rotors.drag_ctrl(omega_rad_s[i])  # and drag = D Omega^2
        data.ctrl[r.spin_act[i]] = omega_rad_s[i]  # servo force 0: the rotors freewheel
    mujoco.mj_forward(r.model, data)
    mujoco.mj_rnePostConstraint(r.model, data)


def _body_acc(r, data):
    acc = np.zeros(6)
    mujoco.mj_objectAcceleration(r.model, data, mujoco.mjtObj.mjOBJ_XBODY, r.quad_body, acc, 1)
    return acc[:3]  # local frame of body "quad" = the paper's body frame


def _euler_equation(pqr, omega):
    o2 = omega**2
    tau = np.array([B * DCG * (o2[1] - o2[3]), B * DCG * (o2[0] - o2[2]), D * (o2[0] - o2[1] + o2[2] - o2[3])])
    o_r = omega[0] - omega[1] + omega[2] - omega[3]
    h = -I_ROTOR * o_r * np.array([0.0, 0.0, 1.0])  # rotors 1, 3 spin up (-z_B)
    w = np.asarray(pqr)
    # freewheeling rotors: their axial inertia does not follow the body's yaw acceleration
    i_eff = TENSOR - 4 * I_ROTOR * np.diag([0.0, 0.0, 1.0])
    return np.linalg.solve(i_eff, tau - np.cross(w, TENSOR @ w + h))


def test_ideal_matches_euler_equation_at_random_states():
    r = rig("ideal")
    data = mujoco.MjData(r.model)
    rng = np.random.default_rng(7)
    for _ in range(50):
        euler = rng.uniform([-1, -1, -3], [1, 1, 3])
        pqr = rng.uniform(-3, 3, 3)
        omega = rng.uniform(1300, 6000, 4) * np.pi / 30
        _set(r, data, euler, pqr, omega)
        expected = _euler_equation(pqr, omega)
        np.testing.assert_allclose(_body_acc(r, data), expected, rtol=2e-6, atol=1e-6 * np.abs(expected).max())


def test_body_rates_mapping_matches_mujoco():
    r = rig("nominal")
    data = mujoco.MjData(r.model)
    rng = np.random.default_rng(3)
    vel = np.zeros(6)
    for _ in range(20):
        euler = rng.uniform([-0.6, -0.9, -3], [0.7, 0.7, 3])
        pqr = rng.uniform(-2, 2, 3)
        state.set_attitude(r, data, euler, pqr)
        mujoco.mj_forward(r.model, data)
        mujoco.mj_objectVelocity(r.model, data, mujoco.mjtObj.mjOBJ_XBODY, r.quad_body, vel, 1)
        x = state.attitude(r, data)
        np.testing.assert_allclose(x[:3], euler, atol=1e-12)
        np.testing.assert_allclose(x[3:], vel[:3], atol=1e-12)
        np.testing.assert_allclose(x[3:], pqr, atol=1e-12)


@pytest.mark.parametrize("axis,u", [(0, (0.05, 0, 0)), (1, (0, 0.05, 0)), (2, (0, 0, 0.01))])
def test_torque_axis_signs(axis, u):
    """Positive torque on one axis accelerates that axis only, by G = 1/I (Table 1)."""
    r = rig("ideal")
    mixer = Mixer(r.rotors)
    omega = mixer.omega_rpm(u) * np.pi / 30
    data = mujoco.MjData(r.model)
    _set(r, data, (0, 0, 0), (0, 0, 0), omega)
    acc = _body_acc(r, data)
    g = gamma.Gamma.from_inertia(TENSOR, I_ROTOR)
    expected = g.input_matrix @ np.asarray(u, float)
    assert acc[axis] > 0
    np.testing.assert_allclose(acc[axis], expected[axis], rtol=5e-3)  # yaw: freewheeling rotor discs, 0.4 %
    others = [i for i in range(3) if i != axis]
    assert np.all(np.abs(acc[others]) < 1e-3 * abs(acc[axis]) + 1e-9)


def test_yaw_from_rotor_differential_follows_d_over_b():
    """Rotors 1, 3 (CCW) faster than 2, 4 at equal total thrust: +yaw, r' = d * sum(s Omega^2) / Izz."""
    r = rig("ideal")
    w13, w24 = 2400 * np.pi / 30, 2000 * np.pi / 30
    omega = np.array([w13, w24, w13, w24])
    data = mujoco.MjData(r.model)
    _set(r, data, (0, 0, 0), (0, 0, 0), omega)
    acc = _body_acc(r, data)
    yaw_torque = D * 2 * (w13**2 - w24**2)
    assert acc[2] > 0
    np.testing.assert_allclose(acc[2], yaw_torque / (IZZ - 4 * I_ROTOR), rtol=1e-4)
    # no roll or pitch torque: roll sees only the Ixz coupling G4 N, pitch nothing
    np.testing.assert_allclose(acc, _euler_equation((0, 0, 0), omega), rtol=1e-6, atol=1e-12)
    assert abs(acc[0]) < 1e-3 * acc[2] and abs(acc[1]) < 1e-9


def test_gamma_model_matches_mujoco():
    """The corrected Gamma model (with the derived gyroscopic signs) against MuJoCo."""
    r = rig("ideal")
    g = gamma.Gamma.from_inertia(TENSOR, I_ROTOR)
    data = mujoco.MjData(r.model)
    rng = np.random.default_rng(11)
    mixer = Mixer(r.rotors)
    for _ in range(30):
        pqr = rng.uniform(-3, 3, 3)
        omega = rng.uniform(1500, 5000, 4) * np.pi / 30
        _set(r, data, rng.uniform(-0.5, 0.5, 3), pqr, omega)
        acc = _body_acc(r, data)
        o_r = omega[0] - omega[1] + omega[2] - omega[3]
        model = gamma.rates_dot(g, pqr, mixer.torques(omega * 30 / np.pi), o_r)
        # the Gamma model's yaw inertia includes the rotor discs, MuJoCo's freewheeling ones do not
        np.testing.assert_allclose(acc, model, rtol=6e-3, atol=2e-3 * np.abs(model).max())


def test_gyroscopic_sign_isolated():
    """p' from rotor momentum alone: +G5 q O_r (and q' = -G9 p O_r)."""
    r = rig("ideal")
    data = mujoco.MjData(r.model)
    w_hi, w_lo = 5000 * np.pi / 30, 3000 * np.pi / 30
    # equal thrust on opposite rotors (no roll/pitch torque), O_r = 2 (w_hi - w_lo) > 0
    omega = np.array([w_hi, w_lo, w_hi, w_lo])
    _set(r, data, (0, 0, 0), (0.0, 2.0, 0.0), omega)
    acc = _body_acc(r, data)
    o_r = 2 * (w_hi - w_lo)
    np.testing.assert_allclose(acc[0], IZZ / (IXX * IZZ - IXZ**2) * (I_ROTOR * o_r * 2.0 + 0.0) + 0.0
                               + (IXZ * (IXX - IYY + IZZ) / (IXX * IZZ - IXZ**2)) * 0.0
                               + IXZ / (IXX * IZZ - IXZ**2) * D * 2 * (w_hi**2 - w_lo**2), rtol=1e-3)
    assert acc[0] > 0
    _set(r, data, (0, 0, 0), (2.0, 0.0, 0.0), omega)
    acc = _body_acc(r, data)
    np.testing.assert_allclose(acc[1], -I_ROTOR * o_r * 2.0 / IYY, rtol=1e-3)


def test_added_masses_sit_where_the_table_says():
    """The added-mass variant's joint-space inertia at zero attitude exceeds nominal's by the
    point masses' m r^2 from ADDED_MASSES (50 g at 0.1 m on roll, 100 g at 0.1 m on pitch)."""
    import mujoco

    from quad3dof.twin import model

    def gimbal_inertia(rig):
        data = mujoco.MjData(rig.model)
        mujoco.mj_forward(rig.model, data)
        full = np.zeros((rig.model.nv, rig.model.nv))
        mujoco.mj_fullM(rig.model, data, full)
        return np.array([full[a, a] for a in rig.dof_adr])

    nominal, added = model.build("nominal"), model.build("added-mass")
    expect = np.zeros(3)  # roll (x), pitch (y), yaw (z) about the pivot
    for _, m, (x, y, z) in model.ADDED_MASSES:
        expect += m * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
    assert gimbal_inertia(added) - gimbal_inertia(nominal) == pytest.approx(expect, abs=1e-8)  # + 1e-9 each


def test_the_thrust_curve_is_table_1s_b_omega_squared():
    """The actuators' thrust curve k (W / W0)^n of the shipped model is Table 1's b Omega^2
    (n = 2, k = b W0^2), typed in here independently."""
    r = rig("ideal")
    w = np.array([150.0, 250.0, 400.0, 600.0])
    np.testing.assert_allclose(r.rotors.thrust_n(w), B * w**2, rtol=1e-3)
    np.testing.assert_allclose(np.abs(r.rotors.drag_arm_m), D / B, rtol=1e-6)


def test_the_body_dampers_torque_is_minus_c_times_the_body_rate_about_each_body_axis():
    """The MJCF's body dampers (site actuators with an affine velocity bias): their generalized force
    on the gimbal is E^T (-C w), the body torque -C w mapped by eq. (9)'s E (w = E q', so a body
    torque does work E^T tau on the hinges), at random tilted states; with C = 0 (the MJCF's
    default) they exert nothing."""
    import dataclasses

    from quad3dof.twin import kinematics, model
    from quad3dof.twin.calibration import RigParameters

    base = RigParameters.of_spec(model.build_spec("handbook")[0])
    assert base.body_damping_nms == (0.0, 0.0, 0.0)
    c = np.array([0.11, 0.23, 0.37])
    p = dataclasses.replace(base, body_damping_nms=tuple(c))
    m = model.build_spec("handbook", parameters=p)[0].compile()
    r = model.rig_from_model(m, "damped", ("roll", "pitch", "yaw"))
    np.testing.assert_allclose(model.body_damping_nms(m), c)
    data = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    body_act = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"body_damping_{a}") for a in "xyz"]
    for _ in range(20):
        euler = rng.uniform([-0.6, -0.9, -3], [0.7, 0.7, 3])
        pqr = rng.uniform(-2, 2, 3)
        state.set_attitude(r, data, euler, pqr)
        mujoco.mj_forward(m, data)
        e = np.column_stack([kinematics.body_rates(euler[0], euler[1], *v) for v in np.eye(3)])
        qfrc = np.array([sum(data.actuator_force[a] * _moment(m, data, a)[r.dof_adr[j]] for a in body_act)
                         for j in range(3)])
        np.testing.assert_allclose(qfrc, e.T @ (-c * pqr), rtol=1e-9, atol=1e-12)


def _moment(m, data, actuator: int) -> np.ndarray:
    """An actuator's moment arm over the dofs (nv,) (MuJoCo's sparse actuator_moment)."""
    dense = np.zeros((m.nu, m.nv))
    mujoco.mju_sparse2dense(dense, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    return dense[actuator]
