"""The per-tick paths on Python floats give numpy's numbers bit for bit; the tuner's compiled loop
follows MuJoCo on the handbook and the identified rig."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad3dof.control.feedback import StateFeedback
from quad3dof.twin import kinematics
from quad3dof.twin.mixer import Mixer
from quad3dof.twin.units import RPM_PER_RAD_S

from support import rig

SPECIALS = (0.0, -0.0, math.inf, -math.inf, math.nan)


def _same(a, b) -> bool:
    return np.asarray(a, dtype=float).tobytes() == np.asarray(b, dtype=float).tobytes()


def test_body_rates_scalar_is_numpys():
    rng = np.random.default_rng(0)
    for scale in (0.01, 1.0, 3.2, 1e4):
        x = rng.uniform(-scale, scale, size=(5000, 5))
        x[:, 2:] *= 10.0
        for row in x.tolist():
            assert _same(kinematics.body_rates_scalar(*row), kinematics.body_rates(*row))
    x = rng.uniform(-2.0, 2.0, size=(5, 1000))
    for a, b in zip(kinematics.body_rates(*x), kinematics.body_rates_rows(x[:2].T, x[2:].T).T):
        assert _same(a, b)


def test_dot_is_matmul():
    """ndarray.dot and @ make the same BLAS call (with fused multiply-adds: plain Python sums differ)."""
    rng = np.random.default_rng(1)
    for shape in ((3, 3), (4, 3), (3, 9), (2, 2)):
        for t in range(3000):
            m = rng.standard_normal(shape) * 10.0 ** rng.uniform(-4, 4)
            x = rng.standard_normal(shape[1]) * 10.0 ** rng.uniform(-4, 4, size=shape[1])
            if t % 3 == 1:
                x[rng.random(shape[1]) < 0.4] = rng.choice(SPECIALS)
            with np.errstate(all="ignore"):
                assert _same(m.dot(x), m @ x)
    big = rng.standard_normal((4, 4))  # the ADRC's blocks are views
    for block in (big[:2, :2], big[:2, 2:]):
        x = rng.standard_normal(2)
        assert _same(block.dot(x), block @ x)


def test_mixer_is_numpys():
    mixer = Mixer(rig("nominal").rotors)
    rng = np.random.default_rng(2)
    for t in range(5000):
        u = rng.standard_normal(3) * 10.0 ** rng.uniform(-4, 1)
        if t % 4 == 1:
            u[rng.integers(3)] = rng.choice(SPECIALS)
        with np.errstate(all="ignore"):
            ref = np.sqrt(np.maximum(mixer._hover2 + mixer.matrix @ u, 0.0)) * RPM_PER_RAD_S
            assert _same(mixer.omega_rpm(u), ref)
    u = rng.standard_normal((3, 7))
    assert _same(mixer.omega_rpm(u), np.sqrt(np.maximum(mixer._hover2 + mixer.matrix @ u, 0.0)) * RPM_PER_RAD_S)


class _NumpyFeedback:
    """StateFeedback.step as numpy expressions (the reference)."""

    def __init__(self, gains, to_torque, period_s, u_max):
        self.k, self.t, self.dt, self.u_max = [gains[:, j].copy() for j in range(gains.shape[1])], to_torque, \
            period_s, u_max
        self.z, self.zr = np.zeros(3), np.zeros(3)

    def step(self, y, ref):
        e = y[:3] - ref
        e[2] = (e[2] + math.pi) % (2.0 * math.pi) - math.pi
        rate = y[3:]
        acc = -(self.k[0] * rate + self.k[1] * e + self.k[2] * self.z)
        if len(self.k) == 4:
            acc -= self.k[3] * self.zr
        if self.u_max is not None:
            free = np.abs(acc) < self.u_max
            acc = np.clip(acc, -self.u_max, self.u_max)
            self.z += self.dt * e * free
            self.zr += self.dt * rate * free
        else:
            self.z += self.dt * e
            self.zr += self.dt * rate
        return self.t @ acc


def test_state_feedback_is_numpys():
    rng = np.random.default_rng(3)
    for cols in (3, 4):
        for u_max in (None, 2.0):
            gains, to_torque = rng.uniform(0.1, 20.0, size=(3, cols)), rng.standard_normal((3, 3))
            fast, ref = StateFeedback(gains, to_torque, 0.02, u_max), _NumpyFeedback(gains, to_torque, 0.02, u_max)
            for k in range(3000):
                y, r = rng.standard_normal(6) * rng.choice([0.0, 0.01, 1.0, 10.0]), rng.standard_normal(3) * 0.1
                if k % 7 == 3:
                    y[rng.integers(6)] = rng.choice(SPECIALS)
                with np.errstate(all="ignore"):
                    assert _same(fast.step(y, r), ref.step(y, r))


# --- the tuner's compiled loop (tuning.fastloop) against MuJoCo -----------------------------------

COST_REL = 0.05  # fast/MuJoCo cost, as tests/test_tune.py's confirmation of the tuned winner
REGULATION_MAX_DEG = 0.25  # measured 0.01 (handbook), 0.14 (identified rig) deg at most over 30 s
TRACKING_RMS_DEG = 0.35  # measured 0.23 deg (handbook) and 0.15 / 0.30 deg (roll / pitch, the identified rig): the square wave's steps, yaw locked


def test_gravity_torque_is_mujocos_static_torque():
    """fastloop.gravity_torque as generalized forces (tau . d omega / d q_dot, through
    twin.kinematics) is MuJoCo's gravity on the gimbal joints, -qfrc_bias at zero velocity: the
    handbook's CG on z_B, the identified rig's CG 3-vector and pitch ring CG, the added masses."""
    import mujoco

    from quad3dof.tuning import fastloop
    from quad3dof.twin import linear, state

    rng = np.random.default_rng(4)
    for variant in ("handbook", "nominal", "added-mass"):
        r = rig(variant)
        gm = linear.gravity_moments(r)
        gravity = np.array([*gm.frame_nm, *gm.pitch_ring_nm])
        data = mujoco.MjData(r.model)
        for euler in [(0.0, 0.0, 0.0), *rng.uniform(-0.6, 0.6, size=(6, 3))]:
            phi, theta, _ = euler
            state.set_attitude(r, data, euler)
            mujoco.mj_forward(r.model, data)
            want = -np.array([data.qfrc_bias[a] for a in r.dof_adr])
            tau = np.array(fastloop.gravity_torque(gravity, math.sin(phi), math.cos(phi), math.sin(theta),
                                                   math.cos(theta)))
            jac = np.array([kinematics.body_rates(phi, theta, *e) for e in np.eye(3)])  # rows: d omega / d e_j
            np.testing.assert_allclose(jac @ tau, want, rtol=1e-9, atol=1e-12 * np.abs(gravity).max())
    assert abs(rig("nominal").rotors.thrust_exponent - 2.0) > 0.1  # the identified rig is not b Omega^2
    assert np.abs(linear.gravity_moments(rig("nominal")).frame_nm[:2]).min() > 1e-3  # its CG is off z_B


def _fast_and_mujoco(variant: str, scenario: str, duration_s: float):
    """The LQIR-DG twin preset (designed on the variant with every axis free) on the fast model and
    on MuJoCo: (fast cost, MuJoCo cost, fast attitude (n, 3), MuJoCo attitude (n, 3))."""
    import dataclasses

    from quad3dof.control import designs
    from quad3dof.control.base import TorqueCommander
    from quad3dof.scenarios import loader
    from quad3dof.tuning import fastloop, tune
    from quad3dof.twin import loop, metrics, model

    sc = loader.find(scenario)
    free = model.variant_spec(sc.variant).free
    plan = dataclasses.replace(sc.plan, duration_s=duration_s, record_poses=False)
    full = rig(variant)
    run_rig = full if len(free) == 3 else rig(variant, free)
    d = designs.design("lqir-dg", full, plan.rate_hz)
    traj = loop.simulate(run_rig, plan, TorqueCommander(d.controller, Mixer(run_rig.rotors)))
    plant = fastloop.FastPlant.build(full, plan, free=free)
    gains, to_torque = d.controller.gains, d.controller._to_torque
    fast = fastloop.cost(plant, gains, to_torque, tune.SATURATION_PENALTY)
    twin = metrics.itse(traj) + tune.SATURATION_PENALTY * metrics.saturation_depth_s(traj)
    return fast, twin, fastloop.trajectory(plant, gains, to_torque)[:, :3], traj.state[:, :3]


@pytest.mark.parametrize("variant", ["handbook", "nominal"])
def test_fast_model_follows_mujoco_on_regulation(variant):
    """Regulation from (10, -8, 20) deg, 30 s: the identified rig (thrust k_i (W / W0)^n per rotor,
    signed drag arms, CG 3-vector, pitch ring CG, viscous friction) as closely as the handbook.
    The attitude bound fails without the lateral CG (2.6 deg), the pitch ring's gravity (0.29 deg),
    per-rotor thrust (4.7 deg) or the damping (9.8 deg on yaw)."""
    fast, twin, att_fast, att_twin = _fast_and_mujoco(variant, "regulation", 30.0)
    assert fast == pytest.approx(twin, rel=COST_REL)
    assert np.degrees(np.abs(att_fast - att_twin)).max() < REGULATION_MAX_DEG


@pytest.mark.parametrize("variant", ["handbook", "nominal"])
def test_fast_model_follows_mujoco_on_tracking(variant):
    """The square waves (20 deg on roll and pitch, yaw locked), 60 s: three steps; the RMS bound
    failed without the lateral CG (0.37 deg), the pitch ring's gravity (0.38) or per-rotor thrust
    (0.73) on the rig file before the inertia was identified too (0.18 deg with them)."""
    fast, twin, att_fast, att_twin = _fast_and_mujoco(variant, "tracking", 60.0)
    assert fast == pytest.approx(twin, rel=COST_REL)
    rms = np.sqrt(np.mean(np.degrees(att_fast - att_twin) ** 2, axis=0))
    assert rms[:2].max() < TRACKING_RMS_DEG and rms[2] == 0.0


def test_tune_on_the_default_variant_runs_the_fast_model(tmp_path):
    """quad3dof tune's default scenario runs on the default (identified) rig: the fast model, not
    the MuJoCo fallback, and every confirmed candidate within COST_REL of its MuJoCo run."""
    import tomllib

    from quad3dof.cli import main
    from quad3dof.scenarios import loader

    assert loader.find("regulation").variant == "nominal"
    out = tmp_path / "g.toml"
    assert main(["tune", "--controller", "lqir-dg", "--iterations", "20", "--duration", "5", "--seed", "1",
                 "--no-record", "--out", str(out)]) == 0
    doc = tomllib.loads(out.read_text())
    assert doc["tune"]["model"] == "fast" and doc["tune"]["nfev"] == 300
    fast, twin = np.array(doc["confirm"]["fast"]), np.array(doc["confirm"]["twin"])
    assert len(fast) == 9 and np.all(np.abs(fast / twin - 1.0) < COST_REL)
