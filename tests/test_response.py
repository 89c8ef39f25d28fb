"""Closed-loop measures (twin/response.py) against analytic responses."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quad3dof.twin import response

from support import SHARED, needs_shared

ZETA, WN = 0.4, 5.0  # [-], [rad/s]


def _second_order(t):
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), analytic."""
    wd = WN * math.sqrt(1 - ZETA**2)
    phi = math.acos(ZETA)
    return 1 - np.exp(-ZETA * WN * t) * np.sin(wd * t + phi) / math.sqrt(1 - ZETA**2)


def test_a_second_order_step_has_its_textbook_overshoot_rise_and_settling():
    dt = 0.02
    t = np.arange(0, 20, dt)
    ref = np.where(t < 2.0, 0.0, 20.0)
    y = np.where(t < 2.0, 0.0, 20.0 * _second_order(np.maximum(t - 2.0, 0.0)))
    r = response.axis_response(t, ref, y)
    assert len(r.steps) == 1
    s = r.steps[0]
    assert s.t_s == pytest.approx(2.0) and s.step_deg == 20.0
    # overshoot exp(-zeta pi / sqrt(1 - zeta^2)); sampled at 50 Hz the peak is within a sample of it
    assert s.overshoot_percent == pytest.approx(100 * math.exp(-ZETA * math.pi / math.sqrt(1 - ZETA**2)), abs=0.3)
    fine = np.linspace(0, 10, 200001)
    yf = _second_order(fine)
    rise = fine[np.argmax(yf >= 0.9)] - fine[np.argmax(yf >= 0.1)]
    assert s.rise_time_s == pytest.approx(rise, abs=2 * dt)
    settle = fine[np.flatnonzero(np.abs(yf - 1) > 0.05)[-1]]
    assert s.settling_time_s == pytest.approx(settle, abs=2 * dt)
    assert abs(s.offset_deg) < 1e-6 and abs(r.offset_deg) < 1e-6
    assert r.limit_cycle is None


def test_a_negative_step_an_offset_and_a_step_that_never_settles():
    dt = 0.02
    t = np.arange(0, 12, dt)
    ref = np.where(t < 1.0, 10.0, np.where(t < 6.0, -10.0, 0.0))
    y = ref.copy()
    y[(t >= 1.0) & (t < 6.0)] = -10.0 + 20.0 * np.exp(-3.0 * (t[(t >= 1.0) & (t < 6.0)] - 1.0)) + 1.5  # 1.5 deg short
    y[t >= 6.0] = 8.0 * np.sin(2 * np.pi * 0.5 * (t[t >= 6.0] - 6.0))  # never settles
    r = response.axis_response(t, ref, y)
    assert [s.step_deg for s in r.steps] == [-20.0, 10.0]
    first, second = r.steps
    assert first.overshoot_percent == 0.0 and first.offset_deg == pytest.approx(1.5, abs=0.01)
    assert first.settling_time_s is None  # its 1.5 deg offset stays outside the 1 deg band (5 % of 20 deg)
    # the response is 0.925 - exp(-3 t) of the step: 10 % at exp(-3 t) = 0.825, 90 % at 0.025
    assert first.rise_time_s == pytest.approx((math.log(1 / 0.025) - math.log(1 / 0.825)) / 3.0, abs=0.03)
    assert second.settling_time_s is None


def test_a_step_that_never_rises_a_step_at_the_logs_end_and_a_diverged_run_are_measured_without_error():
    dt = 0.02
    t = np.arange(0, 10, dt)
    ref = np.where(t < 1.0, 0.0, 20.0)
    slow = np.where(t < 1.0, 0.0, 12.0 * (1 - np.exp(-np.maximum(t - 1.0, 0.0))))  # to 60 % of the step
    (s,) = response.axis_response(t, ref, slow).steps
    assert s.rise_time_s is None and s.settling_time_s is None and s.overshoot_percent == 0.0
    assert s.offset_deg == pytest.approx(-8.0, abs=0.05)
    late = np.where(t < t[-5], 0.0, 20.0)  # a set-point change 5 rows before the end
    (s,) = response.axis_response(t, late, np.zeros_like(t)).steps
    assert s.rise_time_s is None and s.settling_time_s is None and s.hold_s == pytest.approx(4 * dt)
    diverged = slow.copy()
    diverged[300:] = np.nan
    (s,) = response.axis_response(t, ref, diverged).steps
    assert math.isnan(s.overshoot_percent) and s.rise_time_s is None and s.settling_time_s is None


def test_a_limit_cycle_is_found_with_its_amplitude_and_period_and_noise_is_not_one():
    rng = np.random.default_rng(3)
    dt = 0.02
    t = np.arange(0, 30, dt)
    ref = np.zeros_like(t)
    y = 1.5 * np.sin(2 * np.pi * t / 0.8) + rng.normal(0, 0.05, t.size)
    r = response.axis_response(t, ref, y, noise_deg=0.05)
    assert r.limit_cycle is not None
    assert r.limit_cycle.period_s == pytest.approx(0.8, rel=0.03)
    assert r.limit_cycle.amplitude_deg == pytest.approx(1.5, rel=0.1)
    assert response.axis_response(t, ref, rng.normal(0, 0.05, t.size), noise_deg=0.05).limit_cycle is None
    decaying = 3.0 * np.exp(-t / 1.5) * np.sin(2 * np.pi * t / 0.8)
    assert response.axis_response(t, ref, decaying).limit_cycle is None  # dies out before the second half


def test_bad_arrays_are_named():
    with pytest.raises(ValueError, match="t_s, ref_deg, y_deg"):
        response.axis_response(np.arange(5.0), np.zeros(5), np.zeros(4))
    with pytest.raises(ValueError, match="increasing"):
        response.axis_response(np.zeros(5), np.zeros(5), np.zeros(5))


@needs_shared
def test_compare_gives_each_square_wave_step_for_the_log_and_the_twin(capsys):
    """`compare --json` on the +-20 deg square-wave run: per axis the manifest's set-point steps
    (40 deg each, alternating), measured on the log and on the twin."""
    from quad3dof.cli import main

    assert main(["compare", "--manifest", str(SHARED / "rig-data" / "manifest.toml"), "--kind", "closed-loop",
                 "--match", "*data_film_squre_20*", "--json"]) == 0
    run = json.loads(capsys.readouterr().out)["closed_loop"][0]
    assert set(run["response"]) == {"roll", "pitch"}
    for pair in run["response"].values():
        log, twin = pair["log"], pair["twin"]
        assert [abs(s["step_deg"]) for s in log["steps"]] == [40.0] * len(log["steps"]) and len(log["steps"]) >= 3
        assert [s["t_s"] for s in twin["steps"]] == [s["t_s"] for s in log["steps"]]  # the same set-point
        assert all(0 < s["overshoot_percent"] < 100 and 0 < s["rise_time_s"] < 2 for s in log["steps"] + twin["steps"])
