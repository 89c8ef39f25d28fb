"""Fault injection through the one loop, and the numerical guards.

Expected numbers come from outside the fault code: the mixer of eq. (5-8) and Table 1's
inertia for the physics faults, the commanded table for the command faults, the
fault-free run for the AHRS faults.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from quad3dof.control import designs
from quad3dof.control.base import TorqueCommander
from quad3dof.scenarios import loader
from quad3dof.twin import faults, linear, loop
from quad3dof.twin.ahrs import AhrsConfig
from quad3dof.core.errors import InputError
from quad3dof.twin.faults import Fault
from quad3dof.twin.mixer import Mixer

from support import rig

HOVER_RAD_S = 2000.0 * math.pi / 30.0
TABLE1_IYY = 0.03066  # [kg m^2] about the pivot (models/quad3dof.xml, Table 1)


def _hover_plan(duration_s=0.1, rate_hz=1000.0, **kw):
    return loop.RunPlan(duration_s=duration_s, rate_hz=rate_hz, ahrs=AhrsConfig.noiseless(), record_poses=False, **kw)


def _hover(n):
    return loop.Playback(np.full((n, 4), 2000.0))


def _regulation(faults_=(), duration_s=2.0, controller="lqir", variant="handbook"):
    r = rig(variant)
    plan = loop.RunPlan(duration_s=duration_s, attitude0_deg=(5.0, -4.0, 0.0), seed=2, record_poses=False,
                        faults=tuple(faults_))
    return loop.simulate(r, plan, TorqueCommander(designs.make(controller, r, 50.0), Mixer(r.rotors)))


def test_total_loss_of_rotor1_gives_the_torque_the_mixer_predicts_and_ends_with_its_window():
    r = rig("ideal")
    gain0 = float(r.model.actuator_gainprm[r.thrust_act[0], 0])
    fault = Fault("rotor-thrust-loss", 0.0, 0.06, 1.0, rotor=1)
    traj = loop.simulate(r, _hover_plan(faults=(fault,)), _hover(100))
    # the mixer's torques with rotor 1's thrust (and its drag reaction) gone, at hover
    om2 = np.full(4, HOVER_RAD_S**2)
    om2[0] = 0.0
    torque = Mixer(r.rotors).torque_matrix @ om2
    assert torque[0] == 0.0 and torque[1] < 0 and torque[2] < 0  # nose down, yaw CW
    g = linear.rig_gamma(r)
    k = 50  # t = 0.05 s, inside the window; rates grow exactly linearly under MuJoCo's Euler steps
    t = traj.t_s[k]
    assert traj.state[k, 4] == pytest.approx(g.G8 * torque[1] * t, rel=0.005)
    assert traj.state[k, 5] == pytest.approx((g.G4 * torque[0] + g.G11 * torque[2]) * t, rel=0.005)
    # after the window the thrust is back: the body keeps its rates (no torque at hover)
    np.testing.assert_allclose(traj.state[70, 4:], traj.state[99, 4:], rtol=1e-3)  # p drifts by q r coupling
    assert traj.faults[0].took_effect and traj.faults[0].effect_ticks == 60
    assert r.model.actuator_gainprm[r.thrust_act[0], 0] == gain0  # the shared rig is untouched


def test_added_mass_hangs_m_g_x_on_the_pitch_axis_with_the_larger_inertia():
    r = rig("ideal")
    mass0 = r.model.body_mass.copy()
    m, x = 0.1, faults.ADDED_MASS_ARM_M
    fault = Fault("added-mass", 0.0, 0.06, m, rotor=1)
    traj = loop.simulate(r, _hover_plan(faults=(fault,)), _hover(100))
    alpha = -m * 9.81 * x / (TABLE1_IYY + m * x * x)  # mass on the front arm: nose down
    t = traj.t_s[50]
    assert traj.state[50, 4] == pytest.approx(alpha * t, rel=0.005)
    assert abs(traj.state[50, 0]) < 1e-9
    # removed at the window end: the CG is back on the pivot, the pitch rate stays
    assert traj.state[99, 4] == pytest.approx(traj.state[70, 4], rel=1e-3)
    np.testing.assert_array_equal(r.model.body_mass, mass0)


def test_friction_change_is_physical_stiction():
    r = rig("handbook", ("roll",))
    push = Fault("torque-pulse", 0.0, 0.5, 0.05, axis="roll")
    stick = Fault("friction-change", 0.0, 0.5, 1000.0, axis="roll", name="sticky")  # 0.25 N m of Coulomb friction
    free = loop.simulate(r, _hover_plan(0.5, 100.0, faults=(push,)), _hover(50))
    held = loop.simulate(r, _hover_plan(0.5, 100.0, faults=(push, stick)), _hover(50))
    assert abs(np.degrees(free.state[-1, 0])) > 5.0
    assert abs(np.degrees(held.state[-1, 0])) < 0.2  # MuJoCo's friction is a soft constraint: it creeps
    np.testing.assert_array_equal(free.torque_dist_nm[:, 0], 0.05)


def test_stuck_rotor_reads_that_speed_and_the_others_do_not_change():
    r = rig("handbook")
    fault = Fault("rotor-stuck", 0.1, 0.4, 3000.0, rotor=2)
    traj = loop.simulate(r, _hover_plan(0.7, 50.0, faults=(fault,)), _hover(35))
    inside = (traj.t_s >= 0.1) & (traj.t_s < 0.5)
    np.testing.assert_array_equal(traj.omega_cmd_rpm[inside, 1], 3000.0)
    np.testing.assert_array_equal(traj.omega_cmd_rpm[~inside, 1], 2000.0)
    np.testing.assert_array_equal(traj.omega_cmd_rpm[:, [0, 2, 3]], 2000.0)
    np.testing.assert_array_equal(traj.omega_req_rpm, 2000.0)
    k_end = int(np.flatnonzero(inside)[-1])
    assert traj.omega_rpm[k_end, 1] == pytest.approx(3000.0, abs=5.0)  # 19 motor time constants later


def test_latency_delays_by_exactly_n_ticks_and_jitter_never_goes_back():
    r = rig("handbook")
    table = np.array([[2000.0 + k, 2000.0, 2000.0 - k, 2000.0] for k in range(50)])
    lat = Fault("latency", 0.2, 0.4, 3)
    traj = loop.simulate(r, _hover_plan(1.0, 50.0, faults=(lat,)), loop.Playback(table))
    k = np.arange(50)
    inside = (traj.t_s >= 0.2 - 1e-9) & (traj.t_s < 0.6 - 1e-9)
    k0 = int(np.flatnonzero(inside)[0])
    # 3 ticks late; at the onset the ESC gets nothing new until the delayed stream passes the last command sent
    np.testing.assert_array_equal(traj.omega_cmd_rpm[inside, 0], 2000.0 + np.maximum(k[inside] - 3, k0 - 1))
    np.testing.assert_array_equal(traj.omega_cmd_rpm[~inside, 0][:10], 2000.0 + k[~inside][:10])
    jit = Fault("jitter", 0.0, 1.0, 4)
    traj = loop.simulate(r, _hover_plan(1.0, 50.0, faults=(jit,)), loop.Playback(table))
    sent_from = traj.omega_cmd_rpm[:, 0] - 2000.0  # the tick whose command was sent
    assert np.all(np.diff(sent_from) >= 0) and np.all(k - sent_from <= 4) and np.all(k - sent_from >= 0)
    assert len(set((k - sent_from).tolist())) > 2


def test_saturation_clips_to_hover_plus_minus_the_headroom():
    r = rig("handbook")
    table = np.tile([2500.0, 1500.0, 2050.0, 2000.0], (25, 1))
    fault = Fault("rotor-saturation", 0.0, 1.0, 100.0)
    traj = loop.simulate(r, _hover_plan(0.5, 50.0, faults=(fault,)), loop.Playback(table))
    np.testing.assert_array_equal(traj.omega_cmd_rpm, np.tile([2100.0, 1900.0, 2050.0, 2000.0], (25, 1)))
    assert traj.saturated.all()


def test_frozen_ahrs_gives_the_controller_the_value_at_fault_start():
    clean = _regulation()
    frozen = _regulation([Fault("ahrs-frozen", 0.5, 0.5)])
    k = frozen.t_s
    inside = (k >= 0.5 - 1e-9) & (k < 1.0 - 1e-9)
    k0 = int(np.flatnonzero(inside)[0])
    np.testing.assert_array_equal(frozen.measured[:k0 + 1], clean.measured[:k0 + 1])  # same run up to the fault
    np.testing.assert_array_equal(frozen.measured[inside], np.tile(frozen.ahrs_raw[k0], (inside.sum(), 1)))
    after = k >= 1.0
    np.testing.assert_array_equal(frozen.measured[after], frozen.ahrs_raw[after])
    assert frozen.faults[0].effect_ticks == inside.sum() - 1


def test_slow_ahrs_updates_every_n_ticks_and_bias_is_added_exactly():
    slow = _regulation([Fault("ahrs-slow", 0.4, 0.6, 5)])
    idx = np.flatnonzero((slow.t_s >= 0.4 - 1e-9) & (slow.t_s < 1.0 - 1e-9))
    fresh = idx[(idx - idx[0]) % 5 == 0]
    stale = np.setdiff1d(idx, fresh)
    np.testing.assert_array_equal(slow.measured[fresh], slow.ahrs_raw[fresh])
    np.testing.assert_array_equal(slow.measured[stale], slow.measured[stale - 1])
    bias = _regulation([Fault("gyro-bias", 0.4, 0.6, 10.0, axis="pitch")])
    inside = (bias.t_s >= 0.4 - 1e-9) & (bias.t_s < 1.0 - 1e-9)
    d = bias.measured - bias.ahrs_raw
    np.testing.assert_allclose(d[inside, 4], math.radians(10.0), rtol=1e-12)
    np.testing.assert_array_equal(d[:, [0, 1, 2, 3, 5]], 0.0)
    np.testing.assert_array_equal(d[~inside], 0.0)


def test_garbage_samples_are_rejected_and_the_last_good_one_held():
    traj = _regulation([Fault("ahrs-nan", 0.4, 1.0, 0.5)])
    bad = traj.ahrs_rejected
    assert 10 < bad.sum() < 40 and np.all(np.isfinite(traj.measured))
    k = np.flatnonzero(bad)
    np.testing.assert_array_equal(traj.measured[k], traj.measured[k - 1])
    assert traj.faults[0].effect_ticks == bad.sum()
    # garbage at the first tick: nothing good to hold, the run stops and says so
    r = rig("handbook")
    with pytest.raises(loop.DivergedRun) as err:
        loop.simulate(r, _hover_plan(0.2, 50.0, faults=(Fault("ahrs-nan", 0.0, 0.2, 1.0),)), _hover(10))
    assert err.value.quantity == "AHRS sample" and err.value.t_s == 0.0


def test_faults_that_change_nothing_are_errors():
    still = rig("ideal")  # at rest, no noise: a frozen AHRS repeats the same sample
    for fault in (Fault("ahrs-frozen", 0.02, 0.05),
                  Fault("friction-change", 0.0, 0.05, 3.0),  # the ideal rig has no friction
                  Fault("rotor-saturation", 0.0, 0.05, 50.0),  # hover never meets hover +- 50 rpm
                  Fault("torque-pulse", 5.0, 1.0, 0.1, axis="roll")):  # after the run
        with pytest.raises(faults.IneffectiveFault, match="no effect") as err:
            loop.simulate(still, _hover_plan(faults=(fault,)), _hover(100))
        assert not err.value.effect.took_effect and isinstance(err.value, InputError)


def test_fault_validation_names_the_field_and_scenarios_parse_fault_tables():
    with pytest.raises(InputError, match="severity"):
        Fault("rotor-thrust-loss", 1.0, 1.0, 1.5, rotor=1)
    with pytest.raises(InputError, match="rotor"):
        Fault("rotor-stuck", 1.0, 1.0, 2500.0)
    with pytest.raises(InputError, match="whole number"):
        Fault("latency", 1.0, 1.0, 2.5)
    with pytest.raises(InputError, match="duration_s"):
        Fault("latency", 1.0, 0.0, 2)
    with pytest.raises(InputError, match="duration_s"):
        Fault("latency", 1e308, 1e308, 2)  # the window end would be inf (and not JSON)
    base = {"name": "f", "duration_s": 2.0}
    with pytest.raises(InputError) as err:
        loader.parse("x.toml", {**base, "fault": [{"kind": "rotor-fire", "start_s": 1.0, "duration_s": 1.0}]})
    assert "x.toml: fault[0].kind" in str(err.value) and "ahrs-frozen" in str(err.value)
    with pytest.raises(InputError, match="found 'sev'"):
        loader.parse("x.toml", {**base, "fault": [{"kind": "latency", "start_s": 1.0, "duration_s": 1.0, "sev": 2}]})
    sc = loader.parse("x.toml", {**base, "fault": [
        {"kind": "rotor-thrust-loss", "start_s": 1.0, "duration_s": 0.5, "severity": 0.5, "rotor": 3},
        {"kind": "latency", "name": "slow-link", "start_s": 0.5, "duration_s": 1.0, "severity": 2}]})
    assert sc.plan.faults == (Fault("rotor-thrust-loss", 1.0, 0.5, 0.5, rotor=3, name="rotor-thrust-loss"),
                              Fault("latency", 0.5, 1.0, 2.0, name="slow-link"))
    from quad3dof.scenarios import runner

    res = runner.run_scenario(sc, controller="lqir", plan_changes={"record_poses": False}, warn=None)
    assert [f["took_effect"] for f in res.summary.faults] == [True, True]


def test_non_finite_torque_is_named_before_it_reaches_the_model():
    class NanRoll:
        def reset(self):
            self.k = 0

        def step(self, y, ref):
            self.k += 1
            return np.array([np.nan if self.k > 10 else 0.0, 0.0, 0.0])

    r = rig("handbook")
    with pytest.raises(loop.DivergedRun) as err:
        loop.simulate(r, _hover_plan(1.0, 50.0), TorqueCommander(NanRoll(), Mixer(r.rotors)))
    assert err.value.quantity == "torque command L" and err.value.t_s == pytest.approx(0.2)
    assert "t = 0.200 s" in str(err.value)


def test_huge_torque_is_a_named_mujoco_warning_not_a_silent_reset():
    r = rig("handbook")
    plan = _hover_plan(0.5, 50.0, faults=(Fault("torque-pulse", 0.1, 0.1, 1e12, axis="roll"),))
    with pytest.raises(loop.DivergedRun) as err:
        loop.simulate(r, plan, _hover(25))
    assert err.value.quantity == "MuJoCo warning BADQACC" and "joint" in err.value.reason
    assert err.value.t_s == pytest.approx(0.12)  # the step of the tick at 0.1 s
    assert len(err.value.trajectory.t_s) == 6


def _after_step(monkeypatch, tick: int, action, steps_per_tick: int = 20) -> None:
    """Make mujoco.mj_step run `action(data)` once the loop has stepped `tick` ticks (1-based) of
    `steps_per_tick` physics steps (the loop steps a tick at once, or step by step with a lagged
    rotor: twin.rotors)."""
    step = mujoco.mj_step
    done = [0]

    def patched(m, d, nstep=1):
        step(m, d, nstep)
        before = done[0]
        done[0] += nstep
        if before < tick * steps_per_tick <= done[0]:
            action(d)

    monkeypatch.setattr(mujoco, "mj_step", patched)


def test_every_mujoco_warning_stops_the_run(monkeypatch):
    """Not only BADQACC: a full constraint buffer (raised here by hand after the 5th tick) too."""
    def warn(d):
        d.warning[int(mujoco.mjtWarning.mjWARN_CNSTRFULL)].number += 1

    _after_step(monkeypatch, 5, warn)
    with pytest.raises(loop.DivergedRun) as err:
        loop.simulate(rig("handbook"), _hover_plan(0.5, 50.0), _hover(25))
    assert err.value.quantity == "MuJoCo warning CNSTRFULL" and err.value.t_s == pytest.approx(0.1)


def test_fault_noise_is_its_own_stream_and_seeded():
    a = _regulation([Fault("ahrs-dropout", 0.5, 1.0, 0.5)], duration_s=1.6)
    b = _regulation([Fault("ahrs-dropout", 0.5, 1.0, 0.5)], duration_s=1.6)
    np.testing.assert_array_equal(a.measured, b.measured)
    np.testing.assert_array_equal(a.ahrs_raw[:25], _regulation(duration_s=1.6).measured[:25])
    c = dataclasses.replace(loop.RunPlan(duration_s=1.0), faults=(Fault("jitter", 0.0, 1.0, 2),))
    assert c.faults[0].name == "jitter"


def test_matrix_verdicts_follow_the_stated_bounds():
    from quad3dof.scenarios import faultmatrix as fm

    t = fm.FAULT_START_S + np.arange(0, 10.0, 0.02)
    end = fm.FAULT_START_S + 2.0
    quiet = np.full(t.size, 0.5)
    v = fm.verdict(t, quiet, end, None)
    assert v.verdict == "held" and v.recovery_s == 0.0 and v.peak_deg == 0.5
    bump = quiet.copy()
    bump[(t > 11.0) & (t < 13.5)] = 4.0  # back below 1 deg at 13.5 s: 1.5 s after the fault end
    v = fm.verdict(t, bump, end, None)
    assert v.verdict == "held" and v.recovery_s == pytest.approx(1.5)
    assert v.rms_deg == pytest.approx(math.sqrt(np.mean(bump**2)))
    bump[(t > 11.0) & (t < 13.5)] = 6.0
    assert fm.verdict(t, bump, end, None).verdict == "degraded"
    stays = quiet.copy()
    stays[t > 11.0] = 2.0  # never back below 1 deg
    assert fm.verdict(t, stays, end, None).recovery_s is None
    assert fm.verdict(t, stays, end, None).verdict == "degraded"
    lost = quiet.copy()
    lost[t >= 11.3] = 31.0
    v = fm.verdict(t, lost, end, None)
    assert v.verdict == "lost" and v.lost_after_s == pytest.approx(1.3)
    v = fm.verdict(t[:100], quiet[:100], end, fm.FAULT_START_S + 1.98)
    assert v.verdict == "lost" and v.lost_after_s == pytest.approx(1.98)


def test_faults_command_same_bytes_for_any_jobs_and_bad_options_exit_2(tmp_path, capsys):
    from quad3dof.cli import main

    args = ["faults", "--controller", "lqir", "--fault", "ahrs-frozen", "--fault", "latency", "--severity", "high"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert main(args + ["--jobs", "2", "--out", str(tmp_path / "b")]) == 0
    for name in ("faults.csv", "faults.json", "faults.md", "faults.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    import json

    from PIL import Image

    from quad3dof.cli.plots import VERDICT_RGB

    with Image.open(tmp_path / "a" / "faults.png") as img:  # the heat map: a lost cell is drawn red
        pixels = {img.getpixel((x, y)) for x in range(0, img.width, 7) for y in range(0, img.height, 7)}
    assert VERDICT_RGB["lost"] in pixels

    cells = json.loads((tmp_path / "a" / "faults.json").read_text())["cells"]
    assert [(c["kind"], c["verdict"]) for c in cells] == [("none", "held"), ("ahrs-frozen", "lost"),
                                                          ("latency", "held")]
    assert cells[1]["effect"]["took_effect"] and 0 < cells[1]["lost_after_s"] < 3.0
    capsys.readouterr()
    for bad in (["--fault", "rotor-fire"], ["--severity", "extreme"], ["--severity", "2"],
                ["--fault", "latency", "--severity", "2.5"], ["--jobs", "0"], ["--duration", "12"], ["--duration", "1e308"],
                ["--controller", "nope"]):
        try:
            code = main(["faults", "--out", str(tmp_path / "c")] + bad)
        except SystemExit as exc:  # argparse's own errors
            code = exc.code
        assert code == 2, bad
        err = capsys.readouterr().err
        assert err.startswith("quad3dof: error: ") and err.count("\n") == 1, (bad, err)
    # a severity that changes nothing is reported, and the command fails (+-2000 rpm about the
    # 3500 rpm hover stays inside the ESC range the rotors use)
    assert main(["faults", "--controller", "lqr", "--fault", "rotor-saturation", "--severity", "2000",
                 "--out", str(tmp_path / "d")]) == 1
    assert "no effect" in capsys.readouterr().out


def _point_masses_compiled_by_mujoco():
    """The nominal rig with twin/model.py's ADDED_MASSES as child bodies, compiled by MuJoCo.

    (ipos is set to 0: MjSpec's default ipos is NaN, which with explicitinertial puts the
    inertial frame at the body position again, i.e. twice as far out.)"""
    from quad3dof.twin import model

    spec, _, free = model.build_spec("handbook")
    for name, mass, pos in model.ADDED_MASSES:
        child = spec.body("quad").add_body(name=name, pos=list(pos))
        child.mass, child.inertia, child.explicitinertial, child.ipos = mass, [1e-9] * 3, True, [0.0, 0.0, 0.0]
    return model.rig_from_model(spec.compile(), "handbook", free)


def test_two_added_masses_move_the_body_like_point_masses_that_mujoco_compiles():
    """50 g on the arm of rotor 4 and 100 g on the arm of rotor 1, both 0.1 m out (paper 5.4.3,
    twin/model.py ADDED_MASSES): as faults on the nominal rig they move the body like the same
    masses as child bodies compiled by MuJoCo."""
    plan = _hover_plan(0.3, 100.0, attitude0_deg=(3.0, -2.0, 0.0))
    ref = loop.simulate(_point_masses_compiled_by_mujoco(), plan, _hover(30))
    fs = (Fault("added-mass", 0.0, 1.0, 0.05, rotor=4, name="roll-arm"),
          Fault("added-mass", 0.0, 1.0, 0.10, rotor=1, name="pitch-arm"))
    traj = loop.simulate(rig("handbook"), dataclasses.replace(plan, faults=fs), _hover(30))
    assert np.degrees(np.abs(ref.state[-1, :2] - ref.state[0, :2])).max() > 1.0  # the masses do move it
    np.testing.assert_allclose(traj.state, ref.state, rtol=0, atol=1e-6)
    # overlapping windows of the same target compose: half and half again of rotor 1's thrust
    c = Fault("rotor-thrust-loss", 0.0, 0.05, 0.5, rotor=1, name="c")
    d = Fault("rotor-thrust-loss", 0.0, 0.05, 0.5, rotor=1, name="d")
    quarter = loop.simulate(rig("ideal"), _hover_plan(faults=(c, d)), _hover(100))
    once = loop.simulate(rig("ideal"), _hover_plan(faults=(Fault("rotor-thrust-loss", 0.0, 0.05, 0.75, rotor=1),)),
                         _hover(100))
    np.testing.assert_array_equal(quarter.state, once.state)


def test_a_scenario_fault_that_changes_nothing_names_the_file():
    from quad3dof.scenarios import runner

    sc = loader.parse("late.toml", {"name": "late", "duration_s": 1.0, "fault": [
        {"kind": "ahrs-frozen", "start_s": 3.0, "duration_s": 1.0}]})
    with pytest.raises(InputError, match=r"^late.toml: fault ahrs-frozen .*no effect"):
        runner.run_scenario(sc, controller="lqr", plan_changes={"record_poses": False}, warn=None)


def test_non_finite_state_is_named_even_if_mujoco_did_not_warn(monkeypatch):
    r = rig("handbook")

    def poison(d):
        d.qvel[r.dof_adr[1]] = np.nan  # the pitch joint's rate, behind MuJoCo's back

    _after_step(monkeypatch, 7, poison)
    with pytest.raises(loop.DivergedRun) as err:
        loop.simulate(r, _hover_plan(0.5, 50.0), _hover(25))
    assert err.value.quantity == "state q" and err.value.t_s == pytest.approx(0.14)
    assert len(err.value.trajectory.t_s) == 7 and np.all(np.isfinite(err.value.trajectory.state))


def test_the_recording_shows_each_fault_window_and_its_evidence(tmp_path):
    """scenarios/faults.toml: 5 s of prop damage and 2 s of dropout are 250 and 100 ticks at
    1 on /faults/<name>, and each fault's evidence is a text next to it."""
    from rerun.chunk import RrdReader

    from quad3dof.cli import main

    assert main(["run", "faults", "--out", str(tmp_path)]) == 0
    ones: dict[str, float] = {}
    texts = set()
    for chunk in RrdReader(str(tmp_path / "faults.rrd")).store().stream().to_chunks():
        path = str(chunk.entity_path)
        if path.startswith("/faults/") and not chunk.is_static:
            col = chunk.to_record_batch().column("Scalars:scalars")
            ones[path] = ones.get(path, 0.0) + float(sum(sum(v) for v in col.to_pylist() if v))
        if path.startswith("/fault_evidence/"):
            texts.add(path)
    assert ones == {"/faults/prop-damage": 250.0, "/faults/link-dropout": 100.0}
    assert texts == {"/fault_evidence/prop-damage", "/fault_evidence/link-dropout"}


def test_cli_defaults_follow_the_modules_the_parser_must_not_import():
    """The parser keeps the simulation out of start-up, so it spells the matrix's run length
    itself: it must stay faultmatrix's."""
    from quad3dof.cli import build_parser
    from quad3dof.scenarios import faultmatrix

    assert build_parser().parse_args(["faults"]).duration == faultmatrix.DEFAULT_DURATION_S


def test_the_matrix_covers_every_fault_kind():
    from quad3dof.scenarios import faultmatrix

    assert set(faultmatrix.MATRIX) == set(faults.KIND_NAMES)


def test_the_rotor_levels_follow_the_rigs_trim(tmp_path):
    """While the faults act (10-15 s of the base scenario, no fault), rotor-stuck's low level sits
    under rotor 1's command and every rotor-saturation level binds, for each main controller: a
    regenerated models/rig.toml that moves the trims fails here, not as NO EFFECT in the matrix."""
    import numpy as np

    from quad3dof.cli import main
    from quad3dof.scenarios import faultmatrix
    from quad3dof.twin import logio

    hover = 3500.0
    stuck = [s for s, _ in faultmatrix.MATRIX["rotor-stuck"][1]]
    sat = [s for s, _ in faultmatrix.MATRIX["rotor-saturation"][1]]
    end = faultmatrix.FAULT_START_S + 5.0
    for c in faultmatrix.MAIN_CONTROLLERS:
        out = tmp_path / c
        assert main(["run", faultmatrix.BASE_SCENARIO, "--controller", c, "--duration", str(end), "--no-record",
                     "--out", str(out)]) in (0, 1)
        log = logio.read_csv(out / f"{faultmatrix.BASE_SCENARIO}.csv")
        during = np.asarray(log.omega_rpm)[np.asarray(log.t_s) >= faultmatrix.FAULT_START_S]
        trim1 = float(during[:, 0].mean())
        assert 0 < trim1 - stuck[0] < 400 and stuck[1] == hover, (c, trim1, stuck)
        assert float(np.abs(during - hover).max()) > sat[0] > sat[1] > sat[2], (c, sat)
