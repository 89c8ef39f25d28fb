"""The rig chain on the disturbance, ADRC, PID-DOBC and early RCP PID runs: the chain fed the
logged attitude against what the rig logged (its u and its disturbance player's d)."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest
import scipy.io

from quad3dof.control.adrc import AdrcBlock
from quad3dof.control import rig_chain
from quad3dof.identification import manifest
from quad3dof.twin.units import RPM_PER_RAD_S

from support import SHARED, needs_shared

pytestmark = needs_shared

RIG = SHARED / "rig-data"


def _log(pattern):
    return manifest.read_all(RIG / "manifest.toml", pattern=pattern)[0]


def _feed(lg, settings=None):
    """The chain fed the logged attitude and the AHRS's (biased) Euler rates: (rpm, u, d) per row."""
    chain = rig_chain.RigChain(lg.description, lg.sample_time_s, lg.motors_on_s)
    if settings is not None:
        chain.s = settings
    ref = rig_chain.reference_rad(lg.description, lg.t_s)
    out = [(*chain.command(k, np.concatenate([lg.attitude[k], lg.rates[k] + lg.rate_bias]), ref[k]), chain.d.copy())
           for k in range(len(lg.t_s))]
    return tuple(np.array(v) for v in zip(*out))


def _rpm(s: rig_chain.ChainSettings, big_u: np.ndarray) -> np.ndarray:
    """Rotor commands [rpm] of (n, 2) roll and pitch commands in Omega^2 units, by the README's split."""
    u4 = 4.0 * s.hover_rad_s**2
    u1, u2 = big_u.T
    om2 = np.stack([(u4 + 2 * u2) / 4, (u4 + 2 * u1) / 4, (u4 - 2 * u2) / 4, (u4 - 2 * u1) / 4], axis=1)
    return np.clip(np.clip(np.sqrt(np.maximum(om2, 0.0)) * RPM_PER_RAD_S, *s.om_rpm), *rig_chain.ESC_RPM)


# (log, its logged u, u's unit): u_LQIR and u_ADRC in Omega^2 units, u_LQR in rad/s^2 after the limit
LOGGED_U = [("*LQIR_d_1.mat", "u_LQIR", "omega2"), ("*ADRC_d_1.mat", "u_ADRC", "omega2"),
            ("*LQR_d_1.mat", "u_LQR", "rad/s^2")]


@pytest.mark.parametrize("pattern,var,unit", LOGGED_U)
def test_disturbance_runs_reproduce_the_logged_commands_and_disturbance(pattern, var, unit):
    """The game-disturbance runs log their u (in Omega^2 units or rad/s^2) and the disturbance
    player's roll_d, pitch_d.  Their entries give no disturbance gains: the chain computes the
    set-B ones from weights (control.authors), and its d matches the logged d; its rotor
    commands match those of the logged u to < 1 rpm, ADRC_d_1 < 2 rpm (LQR_d_1: its u is bang-bang at +-18, and
    0.24 % of its rows flip sign one tick apart)."""
    lg = _log(pattern)
    c = lg.description["controller"]
    assert rig_chain.supported(lg.description) is None
    assert "disturbance_gains_roll" not in c and "disturbance_gains_pitch" not in c  # weights only
    mat = scipy.io.loadmat(RIG / lg.description["file"])
    rpm, u, d = _feed(lg)
    on = lg.t_s > lg.motors_on_s + 0.5
    d_log = np.stack([mat["roll_d"][:, 0], mat["pitch_d"][:, 0]], axis=1)
    logged = mat[var]
    if logged.dtype.names:  # a Simulink struct log
        logged = logged["signals"][0, 0]["values"][0, 0]
    logged = logged.astype(float)[:, :2]
    s = rig_chain.ChainSettings.of(lg.description)
    big_u = logged if unit == "omega2" else logged / s.inputs[:2]
    diff = np.abs(rpm - _rpm(s, big_u))[on].max(axis=1)
    if unit == "omega2":
        rel = np.abs(d[on, :2] - d_log[on]) / np.sqrt(np.mean(d_log[on] ** 2, axis=0))
        assert np.percentile(rel, 99) < 2e-3  # of the logged d's RMS
        assert np.percentile(diff, 99) < (2.0 if "ADRC" in pattern else 1.0)  # rpm (measured: 0.3, 1.1)
    else:  # d in Omega^2 units: within 0.6 % of its RMS
        rel = np.abs(d[on, :2] - d_log[on]) / np.sqrt(np.mean(d_log[on] ** 2, axis=0))
        assert np.percentile(rel, 99) < 6e-3
        assert np.mean(diff < 1.0) > 0.99


def test_set_b_weights_are_the_manifests_and_give_its_disturbance_gains():
    """SET_B_WEIGHTS_LOG10 is data_film.mat's weights_log10, and the authors' computation on it
    gives the disturbance_gains LQIDG_d_1.mat stores."""
    doc = tomllib.loads((RIG / "manifest.toml").read_text())
    by_file = {e["file"].rsplit("/", 1)[-1]: e for e in doc["log"]}
    assert list(rig_chain.SET_B_WEIGHTS_LOG10) == by_file["data_film.mat"]["controller"]["weights_log10"]
    kd = rig_chain.set_b_disturbance_gains()
    for axis in ("roll", "pitch"):
        np.testing.assert_allclose(kd[axis][:3], by_file["LQIDG_d_1.mat"]["controller"][f"disturbance_gains_{axis}"][:3],
                                   rtol=2e-4)


def test_pid_dobc_logged_disturbance_is_not_the_set_b_player():
    """PID_DOBC_d_1's logged roll_d, pitch_d follow K_d . x_a before the motors start but not
    after (no linear map of the logged state reproduces them); the chain replays the set-B
    player as its structure says.  Substituting the logged d changes the chain's rotor commands
    by a median of 620 rpm: what this log cannot confirm."""
    lg = _log("*PID_DOBC_d_1.mat")
    mat = scipy.io.loadmat(RIG / lg.description["file"])
    d_log = np.stack([mat["roll_d"][:, 0], mat["pitch_d"][:, 0]], axis=1)
    _, _, d = _feed(lg)
    before = (lg.t_s > 1.0) & (lg.t_s < lg.motors_on_s)
    assert np.max(np.abs(d[before, 0] - d_log[before, 0])) < 0.1  # rad/s^2, roll at rest
    after = lg.t_s > lg.motors_on_s + 0.5
    assert np.median(np.abs(d[after, :2] - d_log[after])) > 2.0
    s = rig_chain.ChainSettings.of(lg.description)
    _, u_pid, _ = _feed(lg, dataclasses.replace(s, kd=np.zeros((3, 4)), u_max=math.inf))
    pid = u_pid[:, :2]
    rpm_chain = _rpm(s, np.clip(pid + d[:, :2], -s.u_max, s.u_max) / s.inputs[:2])
    rpm_log = _rpm(s, np.clip(pid + d_log, -s.u_max, s.u_max) / s.inputs[:2])
    assert 200.0 < np.median(np.abs(rpm_chain - rpm_log)[after].max(axis=1)) < 1000.0


def test_adrc_block_reproduces_the_logged_adrc_output():
    """ADRC_d_1 logs u_ADRC = (ADRC output + d) / (A3, B3) and d: the block (b0 1, omega_c 5,
    omega_o 50 rad/s, 0.02 s, +-12) fed the logged angle in degrees gives that output on every row."""
    lg = _log("*ADRC_d_1.mat")
    c = lg.description["controller"]
    mat = scipy.io.loadmat(RIG / lg.description["file"])
    logged = mat["u_ADRC"][:, :2] * np.array([5.18692e-5, 6.9083e-5]) - np.stack([mat["roll_d"][:, 0],
                                                                                  mat["pitch_d"][:, 0]], axis=1)
    blk = AdrcBlock(c["omega_c"], c["omega_o"], c["b0"], c["Ts"], c["u_saturation"], n=2)
    out = np.array([blk.step(np.degrees(lg.attitude[k, :2]), np.zeros(2)) for k in range(len(lg.t_s))])
    assert np.max(np.abs(out - logged)) < 1e-3


def test_adrc_block_places_its_observer_poles_and_rejects_a_constant_disturbance():
    """The observer's error dynamics (I - L C) Phi have the triple eigenvalue exp(-omega_o T);
    on y'' = b0 u + f with a constant f the loop settles on the reference."""
    blk = AdrcBlock(5.0, 50.0, 2.0, 0.02, u_max=math.inf, n=1)
    err = (np.eye(3) - np.outer(blk.gain, [1.0, 0.0, 0.0])) @ blk.phi
    np.testing.assert_allclose(np.linalg.eigvals(err).real, [math.exp(-1.0)] * 3, atol=2e-4)
    y, v, f, u = 0.0, 0.0, -3.0, 0.0
    for _ in range(1000):  # 20 s, a zero-order hold of u over each 0.02 s
        u = float(blk.step(np.array([y]), np.array([1.0]))[0])
        acc = 2.0 * u + f
        y, v = y + v * 0.02 + acc * 0.02**2 / 2, v + acc * 0.02
    assert y == pytest.approx(1.0, abs=1e-6)
    assert 2.0 * u == pytest.approx(-f, rel=1e-6)


def test_rotor_step_and_omega2_gains_act_as_the_manifest_says():
    """disturbance_ADRC: +-100 rad/s on rotors (1, 2) and (3, 4) for 25 < t < 65 s, before the ESC's
    [1300, 6000] rpm (rotors 3, 4 at the 2050 rpm hover hit its floor); the
    early RCP PID runs: the PID output is the Omega^2 differential (Omega2^2 - hover^2 = U1 / 2)."""
    lg = _log("*Disturbance/disturbance_ADRC.mat")
    chain = rig_chain.RigChain(lg.description, 0.02, 0.0)
    y = np.zeros(6)
    quiet, inside = chain.command(int(20.0 / 0.02), y, np.zeros(3))[0], chain.command(int(30.0 / 0.02), y, np.zeros(3))[0]
    step = np.array([100.0, 100.0, -100.0, -100.0]) * RPM_PER_RAD_S  # then the ESC's 1300 rpm floor
    np.testing.assert_allclose(inside, np.clip(quiet + step, *rig_chain.ESC_RPM), atol=1e-9)
    assert inside[0] - quiet[0] == pytest.approx(step[0]) and inside[2] == rig_chain.ESC_RPM[0]
    rcp = _log("*RCP/PID/Roll/Scenario_I.mat")
    c = rcp.description["controller"]
    chain = rig_chain.RigChain(rcp.description, 0.02, 0.0)
    phi = math.radians(-0.5)
    om = chain.command(0, np.array([phi, 0, 0, 0, 0, 0]), np.zeros(3))[0] / RPM_PER_RAD_S
    hover = c["hover_rpm"] / RPM_PER_RAD_S
    assert om[1] ** 2 - hover**2 == pytest.approx(c["roll_kp"] * -phi / 2, rel=1e-9)


def test_mimo_run_is_refused_naming_what_is_missing():
    why = rig_chain.supported(_log("*MIMO_LQIDG.mat").description)
    assert why is not None and "4 x 12 gain matrix" in why and "Quadcopter_system.m" in why
