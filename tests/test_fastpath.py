"""The per-tick paths on Python floats give numpy's numbers bit for bit."""

from __future__ import annotations

import math

import numpy as np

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
