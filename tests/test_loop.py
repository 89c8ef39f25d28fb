"""The fixed-rate loop: rate checks, hold and delay, divergence, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quad3dof.control import designs
from quad3dof.control.base import TorqueCommander
from quad3dof.twin import logio, loop
from quad3dof.twin.ahrs import AhrsConfig
from quad3dof.core.errors import InputError
from quad3dof.twin.mixer import Mixer

from support import rig


def test_rate_that_does_not_divide_is_refused_with_both_numbers():
    with pytest.raises(InputError) as err:
        loop.steps_per_tick(0.001, 30.0)
    assert "1000 Hz" in str(err.value) and "30 Hz" in str(err.value)
    assert loop.steps_per_tick(0.001, 50.0) == 20
    assert loop.steps_per_tick(0.001, 1000.0) == 1
    with pytest.raises(InputError):
        loop.steps_per_tick(0.001, 2000.0)


def _playback_plan(**kw):
    return loop.RunPlan(duration_s=0.2, rate_hz=50.0, ahrs=AhrsConfig.noiseless(), record_poses=False, **kw)


def test_zero_order_hold_and_one_tick_delay():
    r = rig("nominal")
    table = np.array([[2000 + 10 * k, 2100, 2200, 2300] for k in range(10)], float)
    now = loop.simulate(r, _playback_plan(), loop.Playback(table))
    np.testing.assert_array_equal(now.omega_cmd_rpm, table)
    late = loop.simulate(r, _playback_plan(delay_ticks=1), loop.Playback(table))
    np.testing.assert_array_equal(late.omega_cmd_rpm[1:], table[:-1])
    np.testing.assert_array_equal(late.omega_cmd_rpm[0], np.full(4, r.rotors.omega_mean_rpm))


def test_commands_are_clipped_to_esc_range_and_flagged():
    r = rig("nominal")
    table = np.tile([7000.0, 1000.0, 2000.0, 2000.0], (10, 1))
    traj = loop.simulate(r, _playback_plan(), loop.Playback(table))
    np.testing.assert_array_equal(traj.omega_cmd_rpm[0], [6000.0, 1300.0, 2000.0, 2000.0])
    assert traj.saturated.all()


def test_motor_lag_is_first_order_with_the_model_tau():
    """A step of the rotor command: the actual speed follows 1 - exp(-t/tau) (tau = 0.02 s)."""
    r = rig("nominal", ("yaw",))
    table = np.tile([3000.0, 2000.0, 3000.0, 2000.0], (25, 1))
    plan = loop.RunPlan(duration_s=0.5, rate_hz=1000.0, ahrs=AhrsConfig.noiseless(), record_poses=False,
                        omega0_rpm=(2000.0, 2000.0, 2000.0, 2000.0))
    traj = loop.simulate(r, plan, loop.Playback(table))
    k = 20  # 20 ms = one tau
    expected = 2000 + 1000 * (1 - np.exp(-traj.t_s[k] / r.rotors.tau_s))
    assert abs(traj.omega_rpm[k, 0] - expected) < 0.02 * 1000


class _NanController:
    """Zero torque for 25 ticks, then NaN."""

    def reset(self):
        self.k = 0

    def step(self, y, ref):
        self.k += 1
        return np.full(3, np.nan) if self.k > 25 else np.zeros(3)


def test_non_finite_command_stops_the_run_with_its_time():
    r = rig("nominal")
    plan = loop.RunPlan(duration_s=1.0, attitude0_deg=(10.0, 0.0, 0.0), ahrs=AhrsConfig.noiseless())
    with pytest.raises(loop.DivergedRun) as err:
        loop.simulate(r, plan, TorqueCommander(_NanController(), Mixer(r.rotors)))
    assert "not finite" in err.value.reason
    assert err.value.t_s == pytest.approx(0.5)
    assert len(err.value.trajectory.t_s) == round(err.value.t_s * 50)


def test_gimbal_lock_is_divergence():
    r = rig("ideal")
    table = np.tile([6000.0, 2000.0, 1300.0, 2000.0], (500, 1))  # pitch up hard, no stops
    plan = loop.RunPlan(duration_s=10.0, rate_hz=1000.0, ahrs=AhrsConfig.noiseless(), record_poses=False)
    with pytest.raises(loop.DivergedRun) as err:
        loop.simulate(r, plan, loop.Playback(table))
    assert "pitch" in err.value.reason and err.value.t_s < 10.0
    # at 50 Hz the singular gimbal blows up inside a tick: MuJoCo's reset is caught, not hidden
    with pytest.raises(loop.DivergedRun) as err:
        loop.simulate(r, dataclasses.replace(plan, rate_hz=50.0), loop.Playback(table))
    assert "NaN" in err.value.reason or "pitch" in err.value.reason


def _regulation(seed: int):
    r = rig("nominal")
    plan = loop.RunPlan(duration_s=3.0, attitude0_deg=(10.0, -8.0, 20.0), seed=seed, record_poses=False)
    ctl = designs.make("lqir", r, plan.rate_hz)
    return loop.simulate(r, plan, TorqueCommander(ctl, Mixer(r.rotors)))


def test_same_seed_same_bytes_other_seed_other_bytes():
    a, b, c = _regulation(5), _regulation(5), _regulation(6)
    assert logio.trajectory_csv(a) == logio.trajectory_csv(b)
    assert logio.trajectory_csv(a) != logio.trajectory_csv(c)


def test_stops_hold_the_rig_inside_its_range():
    """Nominal: full roll torque drives the body onto its + stop (43 deg), not past it."""
    r = rig("nominal", ("roll",))
    table = np.tile([2000.0, 4000.0, 2000.0, 1300.0], (150, 1))
    plan = loop.RunPlan(duration_s=3.0, ahrs=AhrsConfig.noiseless(), record_poses=False)
    traj = loop.simulate(r, plan, loop.Playback(table))
    roll = np.degrees(traj.state[:, 0])
    assert roll.max() < 43.0 + 2.0 and roll[-1] > 40.0


def test_plan_validation():
    with pytest.raises(InputError):
        loop.RunPlan(duration_s=-1.0)
    with pytest.raises(InputError):
        loop.RunPlan(duration_s=1.0, delay_ticks=2)
    with pytest.raises(InputError):
        dataclasses.replace(loop.RunPlan(duration_s=1.0), seed=-3)


def test_torque_pulse_accelerates_roll_by_g3():
    """A 0.01 N m roll pulse on the ideal body at hover: phi = G3 tau t^2 / 2 (Table 1 G3 = 35.22)."""
    from quad3dof.twin.schedule import TorquePulse

    r = rig("ideal")
    hover = np.full((50, 4), r.rotors.omega_mean_rpm)
    plan = loop.RunPlan(duration_s=0.5, rate_hz=100.0, ahrs=AhrsConfig.noiseless(), record_poses=False,
                        torque_pulses=(TorquePulse(0.0, 1.0, (0.01, 0.0, 0.0)),))
    traj = loop.simulate(r, plan, loop.Playback(hover))
    g3 = 0.0439 / (0.02839 * 0.0439 - 6.87e-7**2)
    t = traj.t_s[-1]
    assert traj.state[-1, 0] == pytest.approx(0.5 * g3 * 0.01 * t * t, rel=0.01)
    assert abs(traj.state[-1, 1]) < 1e-6
    np.testing.assert_array_equal(traj.torque_dist_nm[:, 0], 0.01)


def test_rotor_speed_step_of_eq29_is_added_to_the_commands():
    from quad3dof.twin.schedule import RotorSpeedStep

    r = rig("nominal")
    hover = np.full((50, 4), 2000.0)
    step = RotorSpeedStep(0.2, 0.6, (500.0, 500.0, -500.0, -500.0))
    plan = loop.RunPlan(duration_s=1.0, ahrs=AhrsConfig.noiseless(), record_poses=False, rotor_steps=(step,))
    traj = loop.simulate(r, plan, loop.Playback(hover))
    inside = (traj.t_s > 0.2) & (traj.t_s < 0.6)
    np.testing.assert_array_equal(traj.omega_cmd_rpm[inside], np.tile([2500.0, 2500.0, 1500.0, 1500.0], (inside.sum(), 1)))
    np.testing.assert_array_equal(traj.omega_cmd_rpm[~inside], 2000.0)


def test_ahrs_wraps_yaw_and_noise_is_seeded():
    r = rig("nominal", ("yaw",))
    plan = loop.RunPlan(duration_s=0.1, attitude0_deg=(0.0, 0.0, 179.9), rates0_dps=(0.0, 0.0, 90.0),
                        ahrs=AhrsConfig.noiseless(), record_poses=False)
    traj = loop.simulate(r, plan, loop.Playback(np.full((5, 4), 2000.0)))
    assert traj.state[-1, 2] > np.pi  # the true yaw goes past 180 deg
    assert -np.pi <= traj.measured[-1, 2] < -np.pi + 0.2  # the AHRS reports it wrapped
    noise = AhrsConfig(rate_bias_dps=(1.0, -2.0, 3.0)).noise(20000, np.random.default_rng(0))
    np.testing.assert_allclose(np.degrees(noise[:, 3:].mean(axis=0)), [1.0, -2.0, 3.0], atol=0.01)
    np.testing.assert_allclose(np.degrees(noise[:, :3].std(axis=0)), 0.05, rtol=0.03)


def test_saturation_depth_weighs_each_tick_by_how_far_it_was_clipped():
    """Commands 6030, 6000 + 250, then inside the range: clips of 30, 250 and 0 rpm count
    0.3, 1 and 0 ticks (100 rpm = a whole tick); the tick count says 2."""
    from quad3dof.twin import metrics

    r = rig("nominal")
    rows = [[6030.0, 2000, 2000, 2000]] * 3 + [[2000.0, 2000, 1050.0, 2000]] * 3 + [[2000.0] * 4] * 4
    traj = loop.simulate(r, _playback_plan(), loop.Playback(np.array(rows)))
    np.testing.assert_allclose(traj.clip_rpm, [30.0] * 3 + [250.0] * 3 + [0.0] * 4)
    dt = 1.0 / 50.0
    assert metrics.saturation_depth_s(traj) == pytest.approx((3 * 0.3 + 3 * 1.0) * dt)
    assert np.count_nonzero(traj.saturated) == 6
