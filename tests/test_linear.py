"""Gamma and the linear model: MuJoCo's inertia and linearization against eq. (4), (16)-(18)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from quad3dof.control import lqr
from quad3dof.control.base import channel_models
from quad3dof.twin import gamma, kinematics, linear

from support import riccati_tolerance, rig, rounding_tolerance


def test_gamma_of_table1_by_hand():
    g = gamma.Gamma.from_inertia(gamma.TABLE1_INERTIA, gamma.TABLE1_ROTOR_INERTIA)
    big = 0.02839 * 0.0439 - 6.87e-7**2
    assert g.G3 == pytest.approx(0.0439 / big, rel=1e-12)
    assert g.G8 == pytest.approx(1 / 0.03066, rel=1e-12)
    assert g.G11 == pytest.approx(0.02839 / big, rel=1e-12)
    assert g.G10 == pytest.approx((0.02839 * (0.02839 - 0.03066) + 6.87e-7**2) / big, rel=1e-12)
    assert g.G4 > 0  # tensor entry -Ixz, Ixz = +6.87e-7


def test_ideal_variant_gamma_is_table1():
    g_model = linear.rig_gamma(rig("ideal"))
    g_table = gamma.Gamma.from_inertia(gamma.TABLE1_INERTIA, gamma.TABLE1_ROTOR_INERTIA)
    for name, v in g_table.as_dict().items():
        assert getattr(g_model, name) == pytest.approx(v, rel=2e-5, abs=1e-12), name


@pytest.mark.parametrize("variant", ["ideal", "handbook"])
def test_linearized_b_matches_eq18_within_1_percent(variant):
    """Eq. (18)'s B is for b Omega^2 rotors that are all alike (the identified rig's are not)."""
    r = rig(variant)
    hp = linear.hover_physics(r)
    a_an, b_an = linear.analytic(linear.rig_gamma(r), hp.mgh_nm, hp.damping)
    a_lin, b_lin = linear.linearized(r)
    for i in linear.RATE_ROWS:
        for j in range(3):
            if abs(b_an[i, j]) > 1e-3 * np.abs(b_an).max():
                assert b_lin[i, j] == pytest.approx(b_an[i, j], rel=0.01)
            else:
                assert abs(b_lin[i, j]) < 1e-3 * np.abs(b_an).max()
    np.testing.assert_allclose(b_lin[list(linear.ANGLE_ROWS)], 0.0, atol=1e-9)


def test_handbook_pendulum_term_matches_cg_offset():
    """A's rate/angle entries are G3 m g h and G8 m g h with h = 0.02 m, m = 1.074 kg (rig-data README)."""
    r = rig("handbook")
    a_lin, _ = linear.linearized(r)
    g = linear.rig_gamma(r)
    mgh = 1.074 * 9.81 * 0.02
    assert a_lin[0, 1] == pytest.approx(g.G3 * mgh, rel=0.01)
    assert a_lin[2, 3] == pytest.approx(g.G8 * mgh, rel=0.01)
    assert a_lin[1, 0] == pytest.approx(1.0) and a_lin[3, 2] == pytest.approx(1.0)


def test_dlqir_matches_scipy_dare_and_is_stable():
    r = rig("nominal")
    hp = linear.hover_physics(r)
    ch = channel_models(linear.rig_gamma(r), hp.mgh_nm, hp.damping)[0]
    q = np.diag([1.0, 200.0, 200.0])
    k, s, e = lqr.dlqir(ch, q, 1.0, 0.02)
    ad, bd = lqr.augmented_discrete(ch, 0.02)
    p = scipy.linalg.solve_discrete_are(ad, bd, q, np.eye(1))
    k_ref = np.linalg.solve(np.eye(1) + bd.T @ p @ bd, bd.T @ p @ ad)
    np.testing.assert_allclose(k, k_ref, rtol=riccati_tolerance(p))
    assert np.max(np.abs(np.linalg.eigvals(ad - bd @ k))) < 1.0
    # ZOH of the double integrator with the pendulum term, by the matrix exponential
    cont = np.zeros((3, 3))
    cont[:2, :2] = ch.a
    cont[:2, 2:] = ch.b
    ex = scipy.linalg.expm(cont * 0.02)
    np.testing.assert_allclose(ad[:2, :2], ex[:2, :2], rtol=rounding_tolerance(27))  # the block's assembly: one expm
    np.testing.assert_allclose(bd[:2], ex[:2, 2:], rtol=rounding_tolerance(27))


def test_gamma_model_ode_matches_euler_equations():
    """GammaModel.rhs integrated against Euler's equations with rotor momentum (Table 1)."""
    from scipy.integrate import solve_ivp

    from quad3dof.twin.mixer import Mixer
    from support import rig as _rig

    g = gamma.Gamma.from_inertia(gamma.TABLE1_INERTIA, gamma.TABLE1_ROTOR_INERTIA)
    gm = gamma.GammaModel(g, mgh_nm=0.0)
    omega_rpm = np.array([2100.0, 2080.0, 2000.0, 2020.0])
    w = omega_rpm * np.pi / 30
    torque = Mixer(_rig("ideal").rotors).torques(omega_rpm)
    o_r = w[0] - w[1] + w[2] - w[3]
    h = -gamma.TABLE1_ROTOR_INERTIA * o_r * np.array([0, 0, 1.0])
    tensor = gamma.TABLE1_INERTIA
    x0 = np.array([0.08, -0.05, 0.17, 0.1, -0.05, 0.2])

    def euler(t, x):
        om = x[3:]
        return np.concatenate([kinematics.euler_rates(x[0], x[1], *om),
                               np.linalg.solve(tensor, torque - np.cross(om, tensor @ om + h))])

    t = np.linspace(0, 1.5, 151)
    a = solve_ivp(lambda t, x: gm.rhs(x, torque, o_r), (0, 1.5), x0, t_eval=t, rtol=1e-10, atol=1e-12).y
    b = solve_ivp(euler, (0, 1.5), x0, t_eval=t, rtol=1e-10, atol=1e-12).y
    assert np.degrees(np.abs(a[:3] - b[:3])).max() < 1e-3
    assert np.degrees(np.abs(b[:3, -1] - b[:3, 0])).max() > 5.0


def test_gamma_model_pendulum_term():
    """With m g h, a small roll offset grows like cosh(sqrt(G3 m g h) t) (the inverted pendulum)."""
    from scipy.integrate import solve_ivp

    g = gamma.Gamma.from_inertia(gamma.TABLE1_INERTIA, gamma.TABLE1_ROTOR_INERTIA)
    mgh = 1.074 * 9.81 * 0.02
    gm = gamma.GammaModel(g, mgh_nm=mgh)
    sol = solve_ivp(lambda t, x: gm.rhs(x, np.zeros(3), 0.0), (0, 0.5), [1e-4, 0, 0, 0, 0, 0], rtol=1e-10, atol=1e-14)
    lam = np.sqrt(g.G3 * mgh)
    assert sol.y[0, -1] == pytest.approx(1e-4 * np.cosh(lam * 0.5), rel=1e-4)
