"""Controller designs against independent oracles, and the paper's experiments on the twin."""

from __future__ import annotations

import tomllib

import control as ct
import numpy as np
import pytest
import scipy.linalg

from quad3dof.control import authors, designs, game, lqr, registry
from quad3dof.control.base import ChannelModel
from quad3dof.scenarios import loader, runner

from support import SHARED, needs_shared, riccati_tolerance, rig, rounding_tolerance

DOUBLE_INTEGRATOR = ChannelModel(a=np.array([[0.0, 0.0], [1.0, 0.0]]), b=np.array([[1.0], [0.0]]))
R, RD = 1.0, 1.2764
REFF = 1.0 / (1.0 / R - 1.0 / RD)


@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_game_equals_scaled_lqr_oracle(axis):
    """B_d = B: the game is an LQR with R_eff = (1/R - 1/R_d)^-1, K = R_eff / R K_lqr (conventions.md)."""
    a, b = lqr.augmented_continuous(DOUBLE_INTEGRATOR)
    q = designs.table8_3state(axis)
    d = game.lqir_dg(a, b, q, R, RD)
    k_lqr, _, _ = ct.lqr(a, b, np.diag(q), REFF)
    np.testing.assert_allclose(d.K, REFF / R * k_lqr, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(d.K_d, d.K * R / RD, rtol=1e-9)
    assert game.riccati_residual(a, b, np.diag(q), R, RD, d.P) < 1e-8 * max(1.0, np.abs(d.P).max())
    assert np.all(d.poles.real < 0)


def test_game_gains_of_table8_match_conventions():
    """The published reading: Table 8, unit input gain, R = 1, R_d = 1.2764 (conventions.md)."""
    expected = {"roll": (24.2777, 30.8371, 19.5825), "pitch": (43.2080, 70.8390, 34.8235),
                "yaw": (5.1138, 2.8315, 0.7837)}
    a, b = lqr.augmented_continuous(DOUBLE_INTEGRATOR)
    for axis, k in expected.items():
        np.testing.assert_allclose(game.lqir_dg(a, b, designs.table8_3state(axis), R, RD).K[0], k, atol=1e-4)


def test_sampled_game_equals_scaled_dlqr():
    ad, bd = lqr.augmented_discrete(DOUBLE_INTEGRATOR, 0.02)
    q = (1.0, 200.0, 200.0)
    d = game.dlqir_dg(ad, bd, q, R, 2.0)
    reff = 1.0 / (1.0 / R - 1.0 / 2.0)
    k_lqr, _, _ = ct.dlqr(ad, bd, np.diag(q), reff)
    np.testing.assert_allclose(d.K, reff / R * k_lqr, rtol=1e-7)
    assert d.saddle_margin > 0 and d.spectral_radius < 1


@pytest.mark.parametrize("channel", [DOUBLE_INTEGRATOR,
                                     ChannelModel(a=np.array([[-0.4, 7.4], [1.0, 0.0]]), b=np.array([[31.0], [0.0]]))],
                         ids=["double-integrator", "unstable-pendulum"])
def test_lqr_and_lqir_equal_python_controls(channel):
    """The SciPy Riccati designs of control/lqr.py against python-control's lqr, dlqr and c2d."""
    q2, q3, r, t = (2.0, 50.0), (1.0, 200.0, 300.0), 0.7, 0.02
    k2, s2, _ = ct.lqr(channel.a, channel.b, np.diag(q2), r)
    np.testing.assert_allclose(lqr.lqr(channel, q2, r)[0], k2, rtol=riccati_tolerance(s2))
    a, b = lqr.augmented_continuous(channel)
    k, s, e = lqr.lqir(channel, q3, r)
    k_ct, s_ct, e_ct = ct.lqr(a, b, np.diag(q3), r)
    tol = riccati_tolerance(s_ct)
    np.testing.assert_allclose(k, k_ct, rtol=tol)
    np.testing.assert_allclose(s, s_ct, rtol=tol)
    np.testing.assert_allclose(np.sort_complex(e), np.sort_complex(e_ct), rtol=tol)
    # ZOH: python-control's c2d takes SciPy's expm of the same block, so this checks the block's assembly;
    # two assemblies of one exponential differ by at most its roundings
    sysd = ct.c2d(ct.ss(channel.a, channel.b, np.eye(2), np.zeros((2, 1))), t, method="zoh")
    np.testing.assert_allclose(np.hstack(lqr.discrete(channel, t)), np.hstack([sysd.A, sysd.B]),
                               rtol=rounding_tolerance(27), atol=rounding_tolerance(27) * np.abs(sysd.A).max() * t)
    ad, bd = lqr.augmented_discrete(channel, t)
    kd, sd, _ = ct.dlqr(ad, bd, np.diag(q3), r)
    np.testing.assert_allclose(lqr.dlqir(channel, q3, r, t)[0], kd, rtol=riccati_tolerance(sd))
    kd2, sd2, _ = ct.dlqr(sysd.A, sysd.B, np.diag(q2), r)
    np.testing.assert_allclose(lqr.dlqr(channel, q2, r, t)[0], kd2, rtol=riccati_tolerance(sd2))


def test_game_refusals_name_the_condition():
    a, b = lqr.augmented_continuous(DOUBLE_INTEGRATOR)
    with pytest.raises(game.InfeasibleGame, match="R_d must exceed R"):
        game.lqir_dg(a, b, (1, 1, 1), 1.0, 0.9)
    with pytest.raises(game.InfeasibleGame, match="R_d must exceed R"):
        game.lqir_dg(a, b, (1, 1, 1), 1.0, 1.0)
    a4, b4 = game.four_state_augmentation(DOUBLE_INTEGRATOR.a, DOUBLE_INTEGRATOR.b)
    with pytest.raises(game.InfeasibleGame, match=r"rank 3 of 4.*angle.*integral\(rate\)"):
        game.lqir_dg(a4, b4, (0.02, 65.96, 83.04, 0.0), R, RD)
    # a disturbance with more authority than the control has no saddle point
    with pytest.raises(game.InfeasibleGame):
        game.lqir_dg(a, b, (1, 100, 100), 1.0, 1.5, b_d=5.0 * b)


def test_table8_as_torque_weights_is_unstable_at_50hz():
    """Read as torque weights (B = G), Table 8 puts the rate poles near -650 to -740 rad/s."""
    d = designs.design("lqir-dg", rig("nominal"), 50.0, preset="paper", gammas="paper", units="torque")
    assert not d.stable
    fast = min(p[0] for p in d.report["roll"]["poles"])
    assert -800 < fast < -600
    # independent check: ZOH of the roll channel with its torque gain G3, scipy's expm
    g3 = designs.TABLE10.G3
    k = np.array(d.report["roll"]["K"])
    a, b = lqr.augmented_continuous(ChannelModel(a=DOUBLE_INTEGRATOR.a, b=DOUBLE_INTEGRATOR.b * g3))
    big = np.zeros((4, 4))
    big[:3, :3], big[:3, 3:] = a, b
    ex = scipy.linalg.expm(big * 0.02)
    ad, bd = ex[:3, :3], ex[:3, 3:]
    ad[2] = (0.0, 0.02, 1.0)
    bd[2] = 0.0
    rho = np.max(np.abs(np.linalg.eigvals(ad - bd @ k[None, :])))
    assert rho > 1.0
    assert d.report["roll"]["spectral_radius"] == pytest.approx(rho, rel=1e-6)
    # read as acceleration weights, the same numbers give a stable sampled loop
    assert designs.design("lqir-dg", rig("nominal"), 50.0, preset="paper", gammas="paper").stable


def _manifest_controllers(name):
    doc = tomllib.loads((SHARED / "rig-data" / "manifest.toml").read_text())
    return [log["controller"] for log in doc["log"] if log.get("controller", {}).get("name") == name]


@needs_shared
def test_authors_design_reproduces_the_rig_files_gains():
    """The open-loop Nash RDEs with the stored weights give the gains stored in the rig's files."""
    found = 0
    a, b = authors.double_integrator_4state()
    for c in _manifest_controllers("lqir-dg"):
        w = c.get("weights_log10")
        if not w or len(w) != 9 or "gains_roll" not in c:
            continue
        for axis, sl in (("roll", slice(0, 4)), ("pitch", slice(4, 8))):
            d = authors.nash_rde(a, b, 10.0 ** np.array(w[sl]), 1.0, 10.0 ** w[8])
            np.testing.assert_allclose(d.K[0, :3], c[f"gains_{axis}"][:3], rtol=2e-5)
            if f"disturbance_gains_{axis}" in c:
                np.testing.assert_allclose(d.K_d[0, :3], c[f"disturbance_gains_{axis}"][:3], rtol=2e-4)
            found += 1
    assert found >= 2


def _window_error(res, t0, t1):
    t = res.trajectory.t_s
    sel = (t >= t0) & (t < t1)
    e = np.degrees(np.abs(res.trajectory.state[sel, :2] - res.trajectory.ref[sel, :2]))
    return e.mean(axis=0)


def test_integral_action_rejects_the_eq29_disturbance_and_lqr_does_not():
    sc = loader.find("disturbance")
    err = {c: _window_error(runner.run_scenario(sc, controller=c, plan_changes={"record_poses": False}, warn=None),
                            55.0, 60.0) for c in ("lqr", "lqir", "lqir-dg")}
    # the identified rig's Coulomb friction (0.032 N m on roll) leaves a stick band of 0.1-0.26 deg
    # (measured: lqir 0.09, lqir-dg 0.17 deg on roll); a lost integral would leave degrees
    assert np.all(err["lqir"] < 0.35) and np.all(err["lqir-dg"] < 0.35)
    assert np.all(err["lqr"] > 1.0)  # a proportional loop keeps an offset under a constant torque


def test_integral_controllers_settle_with_the_added_mass():
    sc = loader.find("uncertainty")
    for c in ("lqir", "lqir-dg", "pid", "adrc", "dobc"):
        res = runner.run_scenario(sc, controller=c, plan_changes={"record_poses": False}, warn=None)
        assert np.all(_window_error(res, 35.0, 40.0) < 0.35), c  # the friction's stick band (above)
    res = runner.run_scenario(sc, controller="lqr", plan_changes={"record_poses": False}, warn=None)
    assert _window_error(res, 35.0, 40.0).max() > 1.0


#: (scenario, controller) runs that fail their criteria on the nominal (identified) rig, and why:
#: lqr has no integral action and keeps the offsets the CG and friction torques leave (the rig's
#: own pitch_LQR1 holds pitch off its set-point the same way); the authors' gains and Table 12's
#: PID leave yaw 0.75-12 deg off against the yaw Coulomb friction (0.020 N m)
KNOWN_FAILURES = {("regulation", "lqr"), ("regulation", "lqir-dg-authors"), ("regulation", "pid"),
                  ("tracking", "lqr"), ("tracking", "lqir-dg-authors"), ("disturbance", "lqr"),
                  ("disturbance", "lqir-dg-authors"), ("uncertainty", "lqir-dg-authors"),
                  ("faults", "lqr"), ("faults", "lqir-dg-authors"), ("faults", "pid")}


@pytest.mark.parametrize("scenario", ["regulation"] + [pytest.param(s, marks=pytest.mark.slow)
                                                     for s in ("tracking", "disturbance", "uncertainty", "faults")])
def test_every_controller_passes_every_scenario_but_the_known_failures(scenario):
    """On the identified rig every controller with integral action passes, except where
    docs/controllers.md says why not (the same table); a change either way fails."""
    sc = loader.find(scenario)
    for c in registry.NAMES:
        res = runner.run_scenario(sc, controller=c, plan_changes={"record_poses": False}, warn=None)
        expected = "failed" if (scenario, c) in KNOWN_FAILURES else "passed"
        assert res.status == expected, (scenario, c, res.summary.failures)


def test_gains_json_and_refusals(capsys):
    import json

    from quad3dof.cli import main

    assert main(["gains", "--controller", "lqir-dg", "--gammas", "paper", "--preset", "paper", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(rep["roll"]["K"], (24.2777, 30.8371, 19.5825), atol=1e-4)
    for axis in ("roll", "pitch", "yaw"):
        assert {"K", "K_d", "K_sampled", "poles", "spectral_radius", "phase_margin_deg", "gain_margin"} <= set(rep[axis])
        loop = ct.ss(*lqr.augmented_continuous(DOUBLE_INTEGRATOR), np.atleast_2d(rep[axis]["K"]), 0)
        assert rep[axis]["phase_margin_deg"] == pytest.approx(ct.margin(loop)[1])
    assert main(["gains", "--controller", "lqir-dg", "--rd", "0.9"]) == 2
    assert "R_d must exceed R" in capsys.readouterr().err
    assert main(["gains", "--controller", "lqr", "--rd", "2"]) == 2


def test_mimo_game_matches_per_channel_design_and_couples_roll_and_yaw():
    """With acceleration weights mapped by G, the coupled 9-state game reproduces the
    per-channel design (mapped to torques) up to the G4 roll-yaw coupling: on the handbook rig
    (Ixz = 6.87e-7 kg m^2) within 1e-3; the identified rig's Ixz (-7e-4 kg m^2, models/rig.toml)
    couples more, and the difference grows with it."""
    hb = designs.design("lqir-dg-mimo", rig("handbook"), 50.0)
    assert hb.stable
    assert hb.report["max_relative_difference_from_per_channel"] < 1e-3
    ident = designs.design("lqir-dg-mimo", rig("nominal"), 50.0)
    assert ident.stable and ident.report["max_relative_difference_from_per_channel"] > 10 * \
        hb.report["max_relative_difference_from_per_channel"]
    a, b = designs.mimo_model(designs.design_model(rig("nominal")))
    g = designs.design_model(rig("nominal")).gamma
    assert b[0, 2] == pytest.approx(g.G4) and b[6, 0] == pytest.approx(g.G4) and b[3, 0] == 0.0


def test_comparison_is_the_same_with_any_job_count(tmp_path):
    from quad3dof.cli import main

    comp = tmp_path / "small.toml"
    comp.write_text('kind = "comparison"\nname = "small"\ncontrollers = ["lqir-dg", "pid"]\n'
                    'scenarios = ["regulation"]\nsamples = 2\nseed = 7\n[perturbation]\ninertia_pct = 5.0\n')
    assert main(["run", str(comp), "--duration", "2", "--out", str(tmp_path / "a"), "--jobs", "1"]) == 0
    assert main(["run", str(comp), "--duration", "2", "--out", str(tmp_path / "b"), "--jobs", "2", "--no-record"]) == 0
    for name in ("small.json", "small.csv", "small.md", "small_regulation.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert (tmp_path / "a" / "small.rrd").exists() and not (tmp_path / "b" / "small.rrd").exists()
    import json
    rows = json.loads((tmp_path / "a" / "small.json").read_text())["runs"]
    assert len(rows) == 4 and len({r["perturbation"]["inertia_scale"][0] for r in rows}) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "comparison"\nname = "x"\ncontrollers = ["nope"]\nscenarios = ["regulation"]\n')
    assert main(["run", str(bad)]) == 2


def test_run_says_up_front_when_the_sampled_loop_is_unstable(tmp_path):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "quad3dof", "run", "regulation", "--preset", "paper", "--gammas", "paper",
                          "--units", "torque", "--duration", "2", "--no-record", "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 1
    assert "unstable sampled loop at 50 Hz" in out.stderr


def test_dobc_does_not_observe_a_locked_axis():
    """On the roll-pitch rig (yaw locked) the DOBC's yaw channel is its inner PID exactly (the
    observer would integrate a command it cannot see act), while roll and pitch keep theirs."""
    from quad3dof.control.dobc import Dobc
    from quad3dof.control.pid import Pid

    d = designs.design("dobc", rig("roll-pitch"), 50.0).controller
    assert isinstance(d, Dobc) and d.observed == (True, True, False)
    assert designs.design("dobc", rig("nominal"), 50.0).controller.observed == (True, True, True)
    d.reset()
    pid = Pid(d.gains.pid, np.eye(3), d.period_s)  # the inner loop on its own, in accelerations
    rng = np.random.default_rng(3)
    for _ in range(200):
        y = np.concatenate([rng.normal(0.0, 0.2, 3), rng.normal(0.0, 0.5, 3)])
        d.step(y, np.zeros(3))
        acc = pid.step(y, np.zeros(3))
        assert d._prev_a[2] == acc[2]  # yaw's command is the PID's, bit for bit
    assert d._d[2] == 0.0 and d._d[0] != 0.0 and d._d[1] != 0.0


def test_the_comparisons_cg_range_is_the_shipped_rigs_interval():
    """The Monte Carlo perturbs the CG height over the identified rig's own 95 % interval (a
    regenerated models/rig.toml moves it)."""
    doc = tomllib.loads((loader.SCENARIO_DIR / "comparison.toml").read_text())
    rig = tomllib.loads((loader.SCENARIO_DIR.parent / "models" / "rig.toml").read_text())
    cg_z = rig["terms"]["cg_z"]  # z_B points down: a CG above the pivot is negative
    low, high = doc["perturbation"]["cg_height_m"]
    assert low == pytest.approx(-cg_z["high"], abs=5e-5) and high == pytest.approx(-cg_z["low"], abs=5e-5)
