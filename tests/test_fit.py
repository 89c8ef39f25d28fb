"""The identification of the twin, held against independent sources: the synthetic rig's own
physics and its known truth (tests/synthrig.py imports nothing of quad3dof), the reference fit's
window count, and the twin's own closed loop."""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path
import math

import numpy as np
import pytest

import synthrig
from quad3dof.identification import fit, regression, replay, terms as T, windows, workflow
from quad3dof.identification import logs as logs_lib
from quad3dof.twin import calibration, kinematics, loop, model
from quad3dof.twin.ahrs import AhrsConfig
from quad3dof.twin.calibration import RigParameters
from quad3dof.twin.logio import Log

from support import SHARED, needs_shared

MANIFEST = SHARED / "rig-data" / "manifest.toml"
#: the twin's rings (pitch ring Iyy, pitch ring Izz, yaw ring Izz) [kg m^2] (models/quad3dof.xml): an ideal
#: gimbal has none, so the twin's frame takes their share out (`synthrig.twin_terms`)
RINGS = (3e-4, 2e-4, 4e-4)


def _base() -> RigParameters:
    return RigParameters.of_spec(model.build_spec("handbook")[0])


def _truth_terms(truth: synthrig.Truth) -> np.ndarray:
    base = _base()
    tt = synthrig.twin_terms(truth, base.inertia_kgm2[1], 0.2, calibration.FRAME_MASS_KG, RINGS)
    return np.array([tt[n] for n in T.NAMES])


def _exact_log(run: synthrig.Run) -> Log:
    """A synthetic run as a log of its true states (noise-free, Euler rates)."""
    return Log("exact", run.t_s, run.q_true, kinematics.euler_rates_rows(run.q_true, run.w_true), "euler_rates",
               run.cmd_rpm, run.free, 0.0, (0, len(run.t_s)), np.zeros(3))


NOISE_FREE = dict(noise_angle_deg=0.0, noise_rate_dps=0.0, bias_dps=(0.0, 0.0, 0.0))


@pytest.mark.parametrize("free", [("roll",), ("pitch",), ("yaw",), ("roll", "pitch", "yaw")])
def test_the_synthetic_rig_and_the_twin_are_two_simulators_that_agree(free):
    """A rig both can represent exactly (a speed-regulating ESC, the thrust exponent 2, rotors
    alike, no Coulomb friction), started from the true state: the synthetic rig's RK4 at 1 ms and
    MuJoCo's implicitfast at 1 ms stay within 0.3 deg of each other over 1.5 s of pulses."""
    truth = dataclasses.replace(synthrig.draw(1), esc="speed", exponent=2.0, efficiency=(1.0, 1.0, 1.0, 1.0),
                                coulomb_nm=(0.0, 0.0, 0.0), **NOISE_FREE)
    run = next(r for r in (synthrig.simulate(truth, free, [4, -3, 20], 1.5, 100 + a, "x") for a in range(40))
               if r is not None and synthrig._moves(r))
    w = windows.Window(_exact_log(run), 1, len(run.t_s), "the end", "x")
    q = replay.simulate([w], [T.from_vector(_truth_terms(truth), _base())], 0.001)[0][0]
    err = np.degrees(np.abs(q - run.q_true[1:]))
    assert err.max() < 0.3, err.max(axis=0)
    assert np.degrees(np.ptp(run.q_true, axis=0))[[synthrig.AXES.index(a) for a in free]].min() > 10.0


def test_the_regression_equation_holds_at_the_truth_and_finds_the_nonlinear_terms(tmp_path):
    """On a noise-free synthetic rig (an open-loop ESC: drag with the thrust's exponent; no body
    damping, which the regression leaves to the output-error fit) the
    equation-error residual at the true terms is a few percent of the generalized force, and the
    regression (from the generic prior) puts the thrust exponent within 0.1 and the lag within 10
    ms of the truth, every rotor's thrust within 15 %."""
    truth = dataclasses.replace(synthrig.draw(5), body_damping_nms=(0.0, 0.0, 0.0), **NOISE_FREE)
    synthrig.write(tmp_path, truth, synthrig.runs(truth, 5, plan=synthrig.TRAIN))
    train = workflow.split(workflow.read_logs([], str(tmp_path / "train.toml")), None)[0]
    prior = T.Prior.handbook(_base())
    reg = regression.regress(train, prior, fit.TIMESTEP_S)
    x, xt = np.array(reg.best.x), _truth_terms(truth)
    assert abs(x[T.INDEX["thrust_exponent"]] - truth.exponent) < 0.1
    assert abs(x[T.INDEX["motor_tau"]] - truth.tau_s) < 0.01
    k = [T.INDEX[f"thrust_at_ref_{i}"] for i in range(1, 5)]
    assert np.abs(x[k] / xt[k] - 1).max() < 0.15, x[k] / xt[k]
    eq = regression._Equations(train, prior, fit.TIMESTEP_S)
    g = eq.solve(truth.exponent, truth.exponent, truth.tau_s)
    assert g.cost < 0.5 * reg.points[-1].cost  # the truth's exponent and lag fit better than the grid's worst


@pytest.fixture(scope="module")
def synthetic_rig(tmp_path_factory):
    """Rig 4 of the synthetic draws (a speed-regulating ESC, exponent 2.77, 14 ms lag, 100 Hz logs):
    its training runs, held-out runs, truth, and the default CLI identification's outputs.  One of
    the rigs that meet the target; bench/recovery.py gives the spread over 20 (docs/identification.md)."""
    from quad3dof.cli import main

    folder = tmp_path_factory.mktemp("rig4")
    truth = synthrig.draw(4)
    manifest, held = synthrig.write(folder, truth, synthrig.runs(truth, 4))
    err = io.StringIO()
    import contextlib

    with contextlib.redirect_stderr(err):
        rc = main(["identify", "--manifest", str(manifest), "--out", str(folder / "fit.toml"),
                   "--report", str(folder / "report.html")])
    assert rc == 0
    return folder, truth, held, err.getvalue()


@pytest.mark.slow  # 23 s: a whole default identification of a synthetic rig (CI runs the slow tests too)
def test_default_identify_predicts_a_random_rigs_held_out_runs(synthetic_rig, capsys):
    """From generic priors, the default identify's twin predicts the rig's held-out 3-DoF runs
    (scored whole, from their start) at 90 % NRMSE fit or more on every axis."""
    from quad3dof.cli import main

    folder, _, held, _ = synthetic_rig
    assert main(["compare", *map(str, held), "--params", str(folder / "fit.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    fits = [v for e in out["open_loop"]["logs"] for v in e["fit_percent"].values()]
    assert len(fits) == 6 and min(fits) >= 90.0, fits


@pytest.mark.slow  # shares the identification above
def test_default_identify_recovers_the_rigs_terms(synthetic_rig):
    """The terms the windows inform come back within their printed 95 % intervals (Gauss-Newton on
    the empirical-Bayes error scale) or within 10 % of the truth on the anchored scale; the thrust
    exponent within 0.15 and the lag within 10 ms."""
    folder, truth, _, _ = synthetic_rig
    from quad3dof.core import tomlfile

    doc = tomlfile.read(folder / "fit.toml", "rig file")
    xt = dict(zip(T.NAMES, _truth_terms(truth)))
    informed = [n for n, e in doc["terms"].items() if not e["held_by_prior"]]
    missed = [n for n in informed if not (doc["terms"][n]["low"] <= xt[n] <= doc["terms"][n]["high"]
                                          or abs(doc["terms"][n]["value"] - xt[n]) <= 0.1 * abs(xt[n]))]
    assert len(informed) >= 15 and len(missed) <= 3, missed
    assert abs(doc["terms"]["thrust_exponent"]["value"] - truth.exponent) < 0.15
    assert abs(doc["terms"]["motor_tau"]["value"] - truth.tau_s) < 0.01


@pytest.mark.slow  # on the synthetic rig's 21 s default identification (the fixture)
def test_identify_prints_its_stages_and_progress(synthetic_rig):
    """Progress on stderr, not a terminal here: each stage named, with evaluations and the best cost."""
    lines = synthetic_rig[3].strip().splitlines()
    stages = [line.split(": ")[2].split(",")[0] for line in lines if line.startswith("quad3dof: identify: ")]
    assert [s for s in dict.fromkeys(stages)] == list(fit.STAGES)
    assert any("best cost" in line for line in lines)


@pytest.mark.slow  # on the synthetic rig's 21 s default identification (the fixture)
def test_the_rig_file_is_accepted_by_compare_gains_run_and_export(synthetic_rig, tmp_path, capsys):
    """Every file identify writes is input to the commands that read it: compare (its twin), gains
    and run (its [gamma] and the twin's pendulum), run --params (the twin)."""
    from quad3dof.cli import main
    from quad3dof.identification import rigfile

    folder = synthetic_rig[0]
    f = str(folder / "fit.toml")
    g = rigfile.read_gamma(f)
    assert g.G4 ** 2 < g.G3 * g.G11
    import tomllib

    from quad3dof.identification import terms

    ident = tomllib.loads(Path(f).read_text())["identification"]
    strength = ident["prior_strength"]  # the priors' strengths, as the fit used them
    assert strength["sd"] == {t.name: t.prior_sd for t in terms.TERMS}
    assert (strength["rotor_spread_sd"], strength["arm_spread_sd"]) == (terms.ROTOR_SPREAD_SD, terms.ARM_SPREAD_SD)
    assert all(u["experiment"] and len(u["terms"]) >= 2 for u in ident["unpinned"])
    assert main(["gains", "--controller", "lqir-dg", "--gammas", f, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gammas"] == f
    assert main(["run", "regulation", "--params", f, "--duration", "1", "--no-record", "--out", str(tmp_path / "r")]) \
        in (0, 1)
    assert main(["run", "regulation", "--gammas", f, "--duration", "1", "--no-record", "--out", str(tmp_path / "s")]) \
        in (0, 1)


@pytest.mark.slow  # on the synthetic rig's 21 s default identification (the fixture)
def test_the_gamma_method_writes_a_physical_twin_every_command_accepts(synthetic_rig, tmp_path, capsys):
    """The paper's NLS-TRR of the reduced model, on the same windows: its file carries the fitted
    Gamma (G4^2 < G3 G11 whatever the fit: G4 is fitted as rho sqrt(G3 G11), |rho| < 1) and a twin
    compare replays."""
    from quad3dof.cli import main
    from quad3dof.identification import gamma, rigfile

    folder = synthetic_rig[0]
    out = tmp_path / "gamma.toml"
    assert main(["identify", "--manifest", str(folder / "train.toml"), "--method", "gamma", "--out", str(out)]) == 0
    capsys.readouterr()
    g = rigfile.read_gamma(out)
    assert g.G4 ** 2 < g.G3 * g.G11
    assert main(["compare", *map(str, synthetic_rig[2]), "--params", str(out)]) == 0
    assert main(["gains", "--controller", "lqir", "--gammas", str(out)]) == 0
    v = np.array([1.0] * len(gamma.NAMES))
    v[gamma.NAMES.index("rho")] = gamma.RHO_MAX
    vals = gamma._values(v)
    assert vals["G4"] ** 2 < vals["G3"] * vals["G11"]


@pytest.mark.parametrize("axis", ["roll", "yaw"])
def test_a_scale_move_leaves_its_axis_alone_and_the_refinement_crosses_the_valley(axis, tmp_path):
    """terms.scale_move changes every term that sets an axis's acceleration per torque by one
    factor: a run with only that axis free replays the same (roll exactly; yaw within 3 % of its
    travel over 2 s: the rotors' spin-up reaction and the rings' yaw inertia are not scaled), while a
    3-DoF run moves by tenths of a degree or more (the couplings pin the scale
    weakly, which is why the valley is long and why the refinement is continued across it)."""
    truth = synthrig.draw(4)
    rig_runs = synthrig.runs(truth, 4, plan=((axis, (axis,)), ("all_a", synthrig.AXES)))
    manifest, _ = synthrig.write(tmp_path, truth, rig_runs)
    ws = workflow.split(workflow.read_logs([], str(manifest)), None)[0]
    x = _truth_terms(truth)
    moved = T.scale_move(x, axis, 1.2)
    assert moved[T.INDEX["inertia_xx" if axis == "roll" else "inertia_zz"]] == pytest.approx(1.2 * x[T.INDEX[
        "inertia_xx" if axis == "roll" else "inertia_zz"]])
    a, b = replay.simulate(ws, [T.from_vector(x, _base()), T.from_vector(moved, _base())], fit.TIMESTEP_S)
    single = next(i for i, w in enumerate(ws) if w.log.free == (axis,))
    both = 1 - single
    j = synthrig.AXES.index(axis)
    travel = np.ptp(a[single][:, j])
    assert np.abs(a[single] - b[single]).max() < 0.03 * travel
    assert np.degrees(np.abs(a[both] - b[both])).max() > 0.3


@needs_shared
def test_the_gamma_methods_own_scores_replay_windows_longer_than_the_fitted_span():
    """The reduced model scores whole windows, as the twin's are scored, also those longer than
    the span the fit replays (a 3.7 s pitch run: 184 rows against the 2 s span's 100; the reduced
    model's batch of fitted segments holds only those 100)."""
    from quad3dof.identification import gamma

    lg = workflow.read_logs([], str(MANIFEST), pattern="*OpenLoop/Pitch/Scenario_II.mat")[0]
    w = windows.select(lg)
    assert w is not None and w.rows * lg.sample_time_s > windows.FIT_SPAN_S
    rig = _base()
    v = gamma.start_from(rig, gamma.of_rig(rig))
    whole = gamma._reduced_scores(v, [w])[0]
    assert whole.window_s[1] == pytest.approx(lg.t_s[w.stop - 1])
    assert np.isfinite(whole.rmse_deg["pitch"])


@pytest.mark.parametrize("yaw_scale", [1.0, 1.0 / 3.0])
def test_the_gamma_methods_twin_has_the_reduced_models_input_rows(yaw_scale):
    """to_rig's twin, its Gamma computed by MuJoCo's inertia (`gamma.of_rig`) and scaled back by its
    thrust and drag (`start_from`), gives the reduced model's G3, G8, G11 (within the rings' 1 %
    share) and G4's sign; also when the yaw row asks for an Izz no rigid body has beside the others
    (yaw_scale 1/3: Table 1's d three times the rig's), which the drag arm then takes."""
    from quad3dof.identification import gamma

    base = _base()
    vals = gamma._values(gamma.start_from(base, gamma.of_rig(base)))
    vals.update(G4=0.3 * math.sqrt(yaw_scale), f_yaw=0.5, c_yaw=0.3, G11=vals["G11"] * yaw_scale)
    p = gamma.to_rig(vals, base)
    ixx, iyy, izz, _ = p.inertia_kgm2
    assert izz < ixx + iyy
    back = gamma._values(gamma.start_from(p, gamma.of_rig(p)))
    for name in ("G3", "G8", "G11", "f_yaw", "c_yaw"):
        assert back[name] == pytest.approx(vals[name], rel=0.02), name
    assert np.sign(back["G4"]) == np.sign(vals["G4"])
    if yaw_scale == 1.0:
        assert back["G4"] == pytest.approx(vals["G4"], rel=0.02)


@pytest.mark.slow  # on the synthetic rig's 21 s default identification (the fixture)
def test_the_report_renders_with_a_panel_per_axis(synthetic_rig, tmp_path):
    """The HTML report holds the tables and one plot per window, and headless Chromium renders it."""
    import shutil
    import subprocess

    page = synthetic_rig[0] / "report.html"
    text = page.read_text()
    assert text.count("<img alt=") == len(synthrig.TRAIN) and "Identified terms" in text and "Gamma of the identified twin" in text
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None or subprocess.run([browser, "--version"], capture_output=True, timeout=60).returncode != 0:
        pytest.skip("no working chromium (.ci/run installs it)")
    shot = tmp_path / "shot.png"
    proc = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                           "--disable-background-networking", "--disable-component-update", "--disable-sync",
                           "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,1600",
                           f"--screenshot={shot}", page.as_uri()], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and shot.stat().st_size > 20_000, proc.stderr[-500:]
    import matplotlib.image

    assert matplotlib.image.imread(str(shot)).std() > 0.05  # text, tables and the plots' lines


def test_the_twins_loop_replays_a_window_as_the_fit_simulates_it():
    """One rotor rule (twin.rotors) for the closed loop and the replays: the twin's loop driven by a
    synthetic run's logged commands follows the fit's replay of it within 1e-3 deg."""
    truth = dataclasses.replace(synthrig.draw(2), **NOISE_FREE)
    run = next(r for r in (synthrig.simulate(truth, synthrig.AXES, [3, -2, 10], 1.0, 300 + a, "x")
                           for a in range(40)) if r is not None)
    lg = _exact_log(run)
    w = windows.Window(lg, 0, len(run.t_s), "the end", "3dof")
    p = T.from_vector(_truth_terms(truth), _base())
    fitted = replay.simulate([w], [p], 0.005)[0][0]
    spec, _, axes = model.build_spec("handbook")
    calibration.Calibration(p, 0.005, "test").apply(spec)
    rig = model.rig_from_model(spec.compile(), "identified", axes)
    pqr = kinematics.body_rates(*w.attitude0[:2], *w.euler_rates0)
    rate = 1.0 / lg.sample_time_s
    plan = loop.RunPlan(duration_s=w.rows / rate, rate_hz=rate, attitude0_deg=tuple(np.degrees(w.attitude0)),
                        rates0_dps=tuple(np.degrees(pqr)), omega0_rpm=tuple(lg.omega_rpm[0]),
                        ahrs=AhrsConfig.noiseless(), record_poses=False)
    traj = loop.simulate(rig, plan, loop.Playback(lg.omega_rpm))
    np.testing.assert_allclose(np.degrees(traj.state[:, :3]), np.degrees(fitted), atol=1e-3)


def test_a_csv_logs_gyro_bias_comes_from_its_angle_increments(tmp_path):
    """The synthetic AHRS adds a known bias to the body rates; reading the CSV estimates it from the
    angle increments to 0.05 deg/s."""
    truth = synthrig.draw(3)
    run = synthrig.runs(truth, 3, plan=(("all", synthrig.AXES),))[0]
    (tmp_path / "x.csv").write_text(run.csv_text())
    lg = logs_lib.read_csv(tmp_path / "x.csv")
    np.testing.assert_allclose(np.degrees(lg.rate_bias), truth.bias_dps, atol=0.05)


def test_a_replays_start_rate_is_unbiased_while_the_rig_accelerates():
    """The start rule's local quadratic gives the rate of a constantly accelerating rig exactly
    (a centred mean would too; a one-sided start row would not)."""
    t = np.arange(40) * 0.02
    acc = np.radians(200.0)
    att = np.column_stack([0.5 * acc * t ** 2, np.zeros_like(t), np.zeros_like(t)])
    rates = np.column_stack([acc * t, np.zeros_like(t), np.zeros_like(t)])
    lg = Log("x", t, att, rates, "euler_rates", np.full((40, 4), 2000.0), ("roll",), 0.0, (0, 40), np.zeros(3))
    for row in (0, 1, 20, 39):
        assert windows.start_rates(lg, row)[0] == pytest.approx(acc * t[row], abs=1e-12)


@needs_shared
def test_the_window_rule_finds_the_reference_fits_27_windows():
    logs = workflow.read_logs([], str(MANIFEST), "open-loop")
    train, _, skipped = workflow.split(logs, None)
    fams = [w.family for w in train]
    assert len(train) == 27  # reference-fit.md: 4 pitch (Pitch IV never leaves its stop), 5 roll, 5 yaw, 10, 3
    assert {f: fams.count(f) for f in set(fams)} == {"pitch": 4, "roll": 5, "yaw": 5, "roll-pitch": 10, "3dof": 3}
    assert any("Pitch/Scenario_IV" in p for p, _ in skipped)


@needs_shared
def test_a_diverging_candidate_is_a_nan_replay_and_mujoco_prints_nothing(tmp_path, monkeypatch, capfd):
    """Far from any rig (5 N rotors, exponent 3.6, no damping, a 10 ms step) MuJoCo resets the replay
    of 3DOF/scenario_II part-way; the replay is nan from there (a miss for the residuals), finite
    before, and MuJoCo's warning reaches neither the terminal nor MUJOCO_LOG.TXT."""
    import mujoco

    monkeypatch.chdir(tmp_path)
    lg = workflow.read_logs([], str(MANIFEST), "open-loop", "*3DOF/scenario_II.mat")[0]
    w = windows.select(lg)
    prior = T.Prior.handbook(_base())
    x = np.array(prior.mean)
    for i in range(1, 5):
        x[T.INDEX[f"thrust_at_ref_{i}"]] = 20.0
    x[T.INDEX["thrust_exponent"]] = 3.6
    for a in ("roll", "pitch", "yaw"):
        x[T.INDEX[f"damping_{a}"]] = 0.0
    wild, tame = replay.simulate([w], [T.from_vector(x, prior.base), T.from_vector(prior.mean, prior.base)], 0.01)
    q = wild[0]
    first = int(np.argmax(np.isnan(q).any(axis=1)))
    assert 1 < first < w.rows and np.isnan(q[first:]).all() and np.isfinite(q[:first]).all()
    assert np.isfinite(tame[0]).all()
    out, err = capfd.readouterr()
    assert "WARNING" not in out + err and not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mujoco.get_mju_user_warning() is None  # the handler was put back


def test_every_candidate_the_fit_builds_is_a_physical_rig():
    """terms.physical keeps any vector of values inside the bounds and a rigid body (MuJoCo's
    compiler test of the frame about its CG), so the fit never hands MuJoCo an invalid body."""
    prior = T.Prior.handbook(_base())
    lo, hi = np.array([t.low for t in T.TERMS]), np.array([t.high for t in T.TERMS])
    rng = np.random.default_rng(5)
    for _ in range(50):
        x = T.physical(rng.uniform(lo, hi), prior)
        p = T.from_vector(x, prior.base)
        p.apply_check()
        spec = model.build_spec("handbook")[0]
        p.apply(spec)
        spec.compile()


def test_the_progress_printer_speaks_at_each_stage_and_at_least_every_ten_seconds(monkeypatch):
    from quad3dof.cli import progress

    clock = [0.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    p = progress.StageProgress("identify", out)
    for t, stage in ((0, "regression"), (3, "regression"), (11, "regression"), (12, "screening"), (13, "screening")):
        clock[0] = t
        p(stage, t, 1.0)
    lines = out.getvalue().splitlines()
    assert [line.split(": ")[2].split(",")[0] for line in lines] == ["regression", "regression", "screening"]


def test_scores_replay_whole_windows_and_the_fit_their_first_two_seconds():
    lg = Log("x", np.arange(300) * 0.01, np.zeros((300, 3)), np.zeros((300, 3)), "euler_rates",
             np.full((300, 4), 2000.0), ("roll",), 0.0, (0, 300), np.zeros(3))
    w = windows.Window(lg, 10, 300, "the end", "roll")
    segs = windows.segments(w)
    assert [(s.start, s.stop) for s in segs] == [(10, 111), (110, 210)]
    assert math.isclose(windows.FIT_SPAN_S, 2.0)


@needs_shared
def test_the_shipped_identified_rig_replays_as_its_file_reports():
    """models/rig.toml says how each training window fitted; its parameters replay every window to
    the same figures (the file and today's simulation agree), and the `nominal` variant is that rig."""
    import tomllib

    from quad3dof.identification import manifest
    from quad3dof.twin import variants

    doc = tomllib.loads(variants.IDENTIFIED_PATH.read_text())
    cal = calibration.load(variants.IDENTIFIED_PATH)
    reported = {e["path"].split(": ")[-1]: e["fit_percent"] for e in doc["scores"]["train"]}
    ws = [w for w in map(windows.select, manifest.read_all(MANIFEST, kind="open-loop")) if w is not None]
    by_path = {w.log.source.split(": ")[-1]: w for w in ws}
    assert set(reported) <= set(by_path) and len(reported) == 27
    chosen = [by_path[p] for p in sorted(reported)]
    for w, s in zip(chosen, fit.score(chosen, cal.parameters, cal.timestep_s)):
        for axis, v in s.fit_percent.items():
            assert v == pytest.approx(reported[w.log.source.split(": ")[-1]][axis], abs=0.05), (w.log.source, axis)
    rig = model.build("nominal")
    assert rig.rotors.thrust_exponent == cal.parameters.thrust_exponent
    assert rig.rotors.thrust_at_ref_n == pytest.approx(cal.parameters.thrust_gain, rel=1e-12)


@needs_shared
def test_the_identified_twin_re_runs_closed_loop_logs_closer_to_the_rig_than_the_handbook_twin():
    """pitch_LQR1 (the rig's LQR holding pitch against its CG offset), a log no fit saw: the
    identified twin's re-run through the rig's chain stays within 6 deg RMS of the log, the
    handbook twin's does not (16 deg); the nominal variant (the same rig at 1 ms instead of the
    fit's 5 ms) is within 0.5 deg of it."""
    from quad3dof.identification import compare, manifest
    from quad3dof.twin import variants

    lg = manifest.read_all(MANIFEST, pattern="*LQR/Pitch/pitch_LQR1.mat")[0]
    ident = compare.closed_loop_runs([lg], calibration.load(variants.IDENTIFIED_PATH))[0]
    handbook = compare.closed_loop_runs([lg], None, "handbook")[0]
    nominal = compare.closed_loop_runs([lg])[0]
    assert ident[0].score.rmse_deg["pitch"] < 6.0 < 12.0 < handbook[0].score.rmse_deg["pitch"]
    assert abs(nominal[0].score.rmse_deg["pitch"] - ident[0].score.rmse_deg["pitch"]) < 0.5


def test_the_fit_estimates_a_segments_start_rate_it_was_given_wrong():
    """A noise-free synthetic run (a rig the twin represents exactly, from its true states) whose
    logged start rates are 0.6 deg/s off on every axis: replayed from them the terms at the truth
    miss the log; with the start states estimated (`Problem.with_start_states`) the offset the
    estimate finds is the error put in, within 20 % (first order in the offset; shrunk by the
    offset's prior of 1 deg/s; the two simulators differ by up to 0.3 deg over the run, the test
    above), and the replay error falls by more than 5x."""
    truth = dataclasses.replace(synthrig.draw(1), esc="speed", exponent=2.0, efficiency=(1.0, 1.0, 1.0, 1.0),
                                coulomb_nm=(0.0, 0.0, 0.0), **NOISE_FREE)
    run = next(r for r in (synthrig.simulate(truth, synthrig.AXES, [4, -3, 20], 1.5, 100 + a, "x") for a in range(40))
               if r is not None and synthrig._moves(r))
    lg = _exact_log(run)
    bias = math.radians(0.6)
    lg = dataclasses.replace(lg, rates=lg.rates + bias)  # every logged rate 0.6 deg/s high
    w = windows.Window(lg, 1, len(run.t_s), "the end", "x")
    problem = fit.Problem((w,), (fit.weights(w),), fit.handbook_prior(), dataclasses.replace(
        fit.DEFAULTS, timestep_s=0.001))
    z = T.to_z(_truth_terms(truth))
    estimated = problem.with_start_states(z)
    n = (w.rows - 1) * 3
    plain = problem.residuals([z])[0][:n]
    fitted = estimated.residuals([z])[0]
    u = fitted[n:n + 6]  # (angle, rate) per axis, in prior sds
    rates = u[1::2] * fit.START_RATE_SD_RAD_S
    np.testing.assert_allclose(rates, -bias, rtol=0.2)
    assert np.linalg.norm(fitted[:n]) < np.linalg.norm(plain) / 5
    assert estimated.n_data() == n + 6
