"""The MuJoCo twin's identification: it recovers a known truth from logs the twin made with
secret parameters, and the identified twin's own loop replays a window exactly as the fit
simulated it."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from quad3dof.identification import manifest, twin_fit, windows
from quad3dof.twin import kinematics, loop, model
from quad3dof.twin.ahrs import AhrsConfig
from quad3dof.twin.calibration import Calibration

from support import SHARED, needs_shared

pytestmark = needs_shared
MANIFEST = SHARED / "rig-data" / "manifest.toml"


@pytest.fixture(scope="module")
def rig_windows():
    logs = [lg for lg in manifest.read_all(MANIFEST, kind="open-loop") if lg.omega_rpm is not None]
    return [w for w in (windows.select(lg) for lg in logs) if w is not None and w.family != "other"]


def _with_angles(w: windows.Window, q: np.ndarray) -> windows.Window:
    """The window with its log's angles over the window replaced by q (rows, 3)."""
    att = w.log.attitude.copy()
    att[w.start:w.stop] = q
    return dataclasses.replace(w, log=dataclasses.replace(w.log, attitude=att))


def test_the_window_rule_finds_the_reference_fits_27_windows(rig_windows):
    fams = [w.family for w in rig_windows]
    assert len(rig_windows) == 27  # reference-fit.md: 4 pitch (Pitch IV never leaves its stop), 5 roll, 5 yaw, 10, 3
    assert {f: fams.count(f) for f in set(fams)} == {"pitch": 4, "roll": 5, "yaw": 5, "roll-pitch": 10, "3dof": 3}


@pytest.mark.slow
def test_recovers_secret_parameters_from_logs_the_twin_made(rig_windows):
    base = twin_fit.RigParameters.of_spec(model.build_spec("nominal", visuals=False)[0])
    # the secret: 5-25 % away from the prior on every term (a different thrust curve, CG vector, friction),
    # and a pitch Coulomb friction where the prior has almost none
    secret_x = twin_fit.PRIOR * np.array([1.15, 0.9, 1.1, 0.85, 1.05, 1.2, 0.8, 1.2, 0.8, 1.15, 0.85, 1.2, 1.0, 0.8,
                                          1.25, 0.8, 1.2])
    secret_x[12] = 0.004  # pitch Coulomb friction (the prior's is ~0)
    secret = twin_fit.from_vector(secret_x, base)
    made = [_with_angles(w, q) for w, q in zip(rig_windows, twin_fit.simulate(rig_windows, [secret])[0])]
    found = twin_fit.fit(made, starts=1, max_nfev=80, tol=1e-12)
    x = twin_fit.to_vector(found.parameters)
    rel = dict(zip(twin_fit.NAMES, np.abs(x - secret_x) / np.abs(secret_x)))
    # measured: the thrust of rotors 1 and 3, the exponent and the CG vector come back within 5 %;
    # rotors 2 and 4, the drag arms, the ring and the friction terms within 30 % (the trust region
    # stops short of the truth, at a cost of 0.009 on noise-free data: the finite-difference
    # Jacobian through the friction constraint; the windows are 1 s)
    well = ("thrust_at_ref_1", "thrust_at_ref_3", "thrust_exponent", "cg_x", "cg_y", "cg_z")
    assert max(rel[n] for n in well) < 0.05, {n: round(float(v), 3) for n, v in rel.items()}
    assert max(rel.values()) < 0.3, rel
    fits = sorted(v for s in found.scores_train for v in s.fit_percent.values())
    assert fits[len(fits) // 2] > 97.0  # the median window is reproduced (noise-free data)


def test_the_identified_twins_loop_replays_a_window_as_the_fit_simulated_it(rig_windows):
    w = next(w for w in rig_windows if w.family == "3dof")
    base = twin_fit.RigParameters.of_spec(model.build_spec("nominal", visuals=False)[0])
    params = twin_fit.from_vector(twin_fit.PRIOR, base)
    fitted = twin_fit.simulate([w], [params])[0][0]
    spec, _, axes = model.build_spec("nominal", free=w.log.free)
    Calibration(params, twin_fit.FIT_TIMESTEP_S, "test").apply(spec)
    rig = model.rig_from_model(spec.compile(), "identified", axes)
    pqr = kinematics.body_rates(*w.attitude0[:2], *w.euler_rates0)
    cmd = w.log.omega_rpm[w.start]
    plan = loop.RunPlan(duration_s=w.rows / 50.0, rate_hz=50.0, attitude0_deg=tuple(np.degrees(w.attitude0)),
                        rates0_dps=tuple(np.degrees(pqr)), omega0_rpm=tuple(cmd), ahrs=AhrsConfig.noiseless(),
                        record_poses=False)
    traj = loop.simulate(rig, plan, loop.Playback(np.tile(cmd, (w.rows, 1))))
    np.testing.assert_allclose(np.degrees(traj.state[:, :3]), np.degrees(fitted), atol=1e-3)


def test_the_shipped_identified_rig_replays_as_its_file_reports(rig_windows):
    """models/rig.toml says how each window fitted; its parameters (the `nominal` variant's) replay
    every window to the same figures (the file and today's simulation agree)."""
    import tomllib

    from quad3dof.twin import calibration, variants

    doc = tomllib.loads(variants.IDENTIFIED_PATH.read_text())
    cal = calibration.load(variants.IDENTIFIED_PATH)
    by_path = {w.log.source.split(": ")[-1]: w for w in rig_windows}
    reported = {e["path"].split(": ")[-1]: e["fit_percent"] for e in doc["train"]}
    assert set(reported) == set(by_path)
    ws = [by_path[p] for p in sorted(reported)]
    scores = twin_fit.score(ws, twin_fit.simulate(ws, [cal.parameters], cal.timestep_s)[0])
    for w, s in zip(ws, scores):
        for axis, v in s.fit_percent.items():
            assert v == pytest.approx(reported[w.log.source.split(": ")[-1]][axis], abs=0.05), (w.log.source, axis)
    rig = model.build("nominal")  # the variant: the file's terms at the MJCF's own physics step
    assert rig.timestep_s == variants.timestep_s() and rig.rotors.thrust_exponent == cal.parameters.thrust_exponent
    assert rig.rotors.thrust_at_ref_n == pytest.approx(cal.parameters.thrust_gain, rel=1e-12)


def test_the_identified_twin_re_runs_closed_loop_logs_closer_to_the_rig_than_the_handbook_twin():
    """pitch_LQR1 (the rig's LQR holding pitch against its CG offset): the identified twin's
    re-run through the rig's chain stays within 6 deg RMS of the log, the hand-set twin's does not
    (16 deg); the nominal variant (the same rig at 1 ms instead of the fit's 5 ms) is within
    0.5 deg of it."""
    from quad3dof.identification import compare
    from quad3dof.twin import calibration, variants

    lg = manifest.read_all(MANIFEST, pattern="*LQR/Pitch/pitch_LQR1.mat")[0]
    ident, _ = compare.closed_loop([lg], calibration.load(variants.IDENTIFIED_PATH))
    handbook, _ = compare.closed_loop([lg], None, "handbook")
    nominal, _ = compare.closed_loop([lg], None)  # the shipped identified rig, at the MJCF's 1 ms step
    assert ident[0].score.rmse_deg["pitch"] < 6.0 < 12.0 < handbook[0].score.rmse_deg["pitch"]
    assert abs(nominal[0].score.rmse_deg["pitch"] - ident[0].score.rmse_deg["pitch"]) < 0.5


def test_default_identify_writes_a_rig_file_that_compare_gains_and_run_accept(tmp_path, capsys):
    from quad3dof.cli import main

    out = tmp_path / "rig.toml"
    sel = ["--manifest", str(MANIFEST), "--kind", "open-loop", "--match", "*OpenLoop/Roll/Scenario_I*"]
    assert main(["identify", *sel, "--starts", "1", "--out", str(out)]) == 0  # no --model: the twin
    assert "[rig]" in out.read_text()
    import tomllib

    written = tomllib.loads(out.read_text())  # the moving-axes summary agrees with the file's own windows
    rows = [(e["fit_percent"][a], e["travel_deg"][a]) for e in written["train"] for a in e["fit_percent"]]
    moving = [f for f, travel in rows if travel >= 10.0]
    assert moving and written["moving_axes"]["train"]["fit_percent"] == pytest.approx(np.mean(moving))
    assert f"training, axes moving >= 10 deg: mean fit {np.mean(moving):.1f} % over {len(moving)}" in \
        capsys.readouterr().out
    assert main(["compare", *sel, "--params", str(out)]) == 0
    assert main(["gains", "--controller", "lqir-dg", "--gammas", str(out), "--json"]) == 0
    assert main(["run", "regulation", "--gammas", str(out), "--duration", "1", "--no-record",
                 "--out", str(tmp_path / "run")]) in (0, 1)  # a run (its criteria need the full 30 s)
    assert (tmp_path / "run" / "regulation.json").exists()
    assert main(["run", "regulation", "--params", str(out), "--duration", "1", "--no-record",
                 "--out", str(tmp_path / "on_rig")]) in (0, 1)
    summary = json.loads((tmp_path / "on_rig" / "regulation.json").read_text())
    assert summary["settings"]["params"] == str(out) and summary["settings"]["physics_timestep_s"] == 0.005


def test_compare_recording_shows_log_model_error_and_rotor_commands(tmp_path):
    from quad3dof.cli import main
    from quad3dof.twin import variants
    from rerun.chunk import RrdReader

    sel = ["--manifest", str(MANIFEST), "--match", "*OpenLoop/3DOF/scenario_I.mat"]
    assert main(["compare", *sel, "--params", str(variants.IDENTIFIED_PATH), "--out", str(tmp_path)]) == 0
    paths = {str(c.entity_path) for c in RrdReader(str(tmp_path / "compare.rrd")).store().stream().to_chunks()}
    for axis in ("roll", "pitch", "yaw"):
        assert {f"/compare/log00/angles/{axis}_log_deg", f"/compare/log00/angles/{axis}_twin_deg",
                f"/compare/log00/error/{axis}_deg"} <= paths
    assert "/compare/log00/rotors/omega1_cmd_rpm" in paths


def test_identify_writes_a_report_that_renders_its_plots(tmp_path):
    """The HTML report holds the tables and one plot per window, and headless Chromium renders it."""
    import shutil
    import subprocess

    from quad3dof.cli import main

    page = tmp_path / "report.html"
    sel = ["--manifest", str(MANIFEST), "--kind", "open-loop", "--match", "*OpenLoop/Roll/Scenario_I.mat",
           "--validate", "none", "--starts", "1"]
    assert main(["identify", *sel, "--report", str(page)]) == 0
    text = page.read_text()
    assert text.count("<img alt=") == 1 and "data:image/png;base64," in text and "Identified terms" in text
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None or subprocess.run([browser, "--version"], capture_output=True, timeout=60).returncode != 0:
        pytest.skip("no working chromium (.ci/run installs it)")
    shot = tmp_path / "shot.png"
    proc = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                           "--disable-background-networking",
                           "--disable-component-update", "--disable-sync", "--no-first-run",
                           f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,1600",
                           f"--screenshot={shot}", page.as_uri()], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and shot.stat().st_size > 20_000, proc.stderr[-500:]
    import matplotlib.image

    pixels = matplotlib.image.imread(str(shot))
    assert pixels.std() > 0.05  # not a blank page: text, tables and the plot's lines


@pytest.fixture(scope="module")
def pitch_only_fit(rig_windows):
    """A fit of the 4 pitch windows replayed by the twin at a known truth (10 % above the prior)."""
    base = twin_fit.RigParameters.of_spec(model.build_spec("nominal", visuals=False)[0])
    pitch = [w for w in rig_windows if w.family == "pitch"]
    truth = twin_fit.from_vector(twin_fit.PRIOR * 1.1, base)
    made = [_with_angles(w, q) for w, q in zip(pitch, twin_fit.simulate(pitch, [truth])[0])]
    return twin_fit.fit(made, starts=1, max_nfev=8, hold_nfev=4)


def test_terms_the_windows_cannot_see_are_held_at_their_prior_and_named(pitch_only_fit):
    """With only pitch free, roll's and yaw's friction act on welded axes: no replay moves with
    them (a known truth of the model), so each is held at its prior with the reason."""
    held = {h.name: h for h in pitch_only_fit.held}
    prior = dict(zip(twin_fit.NAMES, twin_fit.PRIOR))
    unseen = ("friction_roll", "friction_yaw", "damping_roll", "damping_yaw")
    x = twin_fit.to_vector(pitch_only_fit.parameters)
    ws = list(pitch_only_fit.train)
    same = twin_fit.simulate(ws, [twin_fit.from_vector(np.where([n in unseen for n in twin_fit.NAMES], v, x),
                                                       pitch_only_fit.parameters) for v in (0.0, 0.25)])
    for a, b in zip(*same):  # the truth the rule must find: no replay moves with them
        np.testing.assert_array_equal(a, b)
    for name in unseen:
        h = held[name]
        assert h.prior == prior[name]
        assert h.text == f"held at prior {prior[name]:.6g} {h.unit}: {h.reason}" and "unbounded" in h.reason
    assert held["friction_yaw"].text.startswith("held at prior 0.019 N m: ")
    for k, name in enumerate(twin_fit.NAMES):
        e = pitch_only_fit.terms[k]
        assert e.name == name and e.held == (name in held)
        if name in held:
            assert x[k] == prior[name] and e.value == prior[name]
    assert len(held) < len(twin_fit.NAMES)  # the pitch data still fit some terms
    assert pitch_only_fit.before_hold is not None
    doc = twin_fit.document(pitch_only_fit)
    assert doc["held_at_prior"]["friction_yaw"]["text"] == held["friction_yaw"].text
    assert doc["terms"]["friction_yaw"]["held"] is True


def test_the_bootstrap_draws_runs_and_is_the_same_for_any_jobs(pitch_only_fit):
    one = twin_fit.bootstrap(pitch_only_fit, 2, seed=3, jobs=1, max_nfev=2)
    two = twin_fit.bootstrap(pitch_only_fit, 2, seed=3, jobs=2, max_nfev=2)
    assert one.values == two.values and one.draws == two.draws and (one.low, one.high) == (two.low, two.high)
    n = len(pitch_only_fit.train)
    for k, d in enumerate(one.draws):  # the runs drawn: numpy's generator on (seed, resample index)
        assert list(d) == list(np.random.default_rng(np.random.SeedSequence([3, k])).integers(0, n, n))
    assert set(one.names) == set(twin_fit.NAMES) - {h.name for h in pitch_only_fit.held}
    v = np.array(one.values)
    np.testing.assert_array_equal(one.low, np.percentile(v, 5, axis=0))
    np.testing.assert_array_equal(one.high, np.percentile(v, 95, axis=0))
    assert all(lo <= hi for lo, hi in zip(one.low, one.high))


@pytest.mark.slow
def test_identify_bootstrap_writes_intervals_and_held_terms(tmp_path, capsys):
    from quad3dof.cli import main

    out = tmp_path / "rig.toml"
    sel = ["--manifest", str(MANIFEST), "--kind", "open-loop", "--match", "*OpenLoop/Roll/Scenario_I.mat",
           "--validate", "none", "--starts", "1"]
    assert main(["identify", *sel, "--bootstrap", "1", "--seed", "0", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    import tomllib

    written = tomllib.loads(out.read_text())
    assert written["bootstrap"]["resamples"] == 1 and written["bootstrap"]["seed"] == 0
    held = written["held_at_prior"]
    assert "friction_yaw" in held and held["friction_yaw"]["text"].startswith("held at prior 0.019 N m: ")
    assert doc["held_at_prior"] == held and set(doc["bootstrap"]["terms"]) == set(written["bootstrap"]["terms"])
    assert "friction_yaw" not in doc["bootstrap"]["terms"]
    assert main(["identify", *sel, "--bootstrap", "2", "--extras", "cg"]) == 2
    assert "--bootstrap" in capsys.readouterr().err


def test_a_diverging_candidate_is_a_nan_replay_and_mujoco_prints_nothing(rig_windows, tmp_path, monkeypatch,
                                                                        capfd):
    """Far from the optimum (5 N rotors, exponent 4, no damping, a 10 ms step) MuJoCo resets the
    replay of 3DOF/scenario_II part-way; the replay is nan from there (a miss for the residuals),
    finite before, and MuJoCo's warning reaches neither the terminal nor MUJOCO_LOG.TXT."""
    import mujoco

    monkeypatch.chdir(tmp_path)
    w = next(w for w in rig_windows if w.log.source.endswith("3DOF/scenario_II.mat"))
    base = twin_fit.RigParameters.of_spec(model.build_spec("handbook", visuals=False)[0])
    x = twin_fit.PRIOR.copy()
    x[:4], x[4], x[5:7], x[14:] = 5.0, 4.0, 0.5, 0.0
    wild, prior = twin_fit.simulate([w], [twin_fit.from_vector(x, base), twin_fit.from_vector(twin_fit.PRIOR, base)],
                                    timestep_s=0.01)
    q = wild[0]
    first = int(np.argmax(np.isnan(q).any(axis=1)))
    assert 1 < first < w.rows and np.isnan(q[first:]).all() and np.isfinite(q[:first]).all()
    assert np.isfinite(prior[0]).all()
    out, err = capfd.readouterr()
    assert "WARNING" not in out + err and not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mujoco.get_mju_user_warning() is None  # the handler was put back


def test_fit_refuses_a_start_that_is_not_one_value_per_term(rig_windows):
    from quad3dof.twin.errors import InputError

    for bad in (np.zeros(3), np.full(len(twin_fit.TERMS), np.nan)):
        with pytest.raises(InputError) as e:
            twin_fit.fit(rig_windows[:1], x0=bad)
        assert e.value.where == "x0"
