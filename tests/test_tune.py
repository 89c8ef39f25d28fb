"""quad3dof tune: TCACS over the twin, reproducible, and its gains file loads everywhere."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from quad3dof.cli import main
from quad3dof.tuning import tune


def test_tune_same_seed_same_file_with_any_jobs_and_it_loads(tmp_path, capsys):
    args = ["tune", "--controller", "lqir-dg", "--ants", "4", "--iterations", "3", "--duration", "4", "--seed", "2",
            "--simulator", "twin"]
    assert main([*args, "--out", str(tmp_path / "a.toml")]) == 0
    assert main([*args, "--jobs", "2", "--out", str(tmp_path / "b.toml")]) == 0
    a = (tmp_path / "a.toml").read_bytes()
    assert a == (tmp_path / "b.toml").read_bytes()
    doc = tomllib.loads(a.decode())
    assert doc["tune"]["nfev"] == 12 and doc["tune"]["seed"] == 2
    hist = doc["history"]["best_cost"]
    assert len(hist) == 3 and all(x >= y for x, y in zip(hist, hist[1:]))  # the best never gets worse
    assert doc["weights"]["r_d"] > 1.0  # R_d > R enforced by the bounds
    # the best cost is what a run with those gains measures (ITSE over the same 4 s)
    capsys.readouterr()
    out = tmp_path / "run"
    main(["run", "regulation", "--gains", str(tmp_path / "a.toml"), "--duration", "4", "--no-record", "--out", str(out)])
    m = json.loads((out / "regulation.json").read_text())["metrics"]
    assert m["itse"] + tune.SATURATION_PENALTY * m["saturation_depth_s"] == pytest.approx(doc["tune"]["best_cost"], rel=1e-9)
    assert main(["gains", "--controller", "lqir-dg", "--gains", str(tmp_path / "a.toml"), "--json"]) == 0


def test_search_space_and_refusals(tmp_path):
    names, bounds = tune.space("lqir-dg")
    assert len(names) == 10 and bounds[-1][0] > 0  # 9 Q entries + log10 R_d > 0
    w = tune.preset_from("lqir-dg", np.zeros(10))
    assert w.roll == (1.0, 1.0, 1.0) and w.r_d == 1.0
    assert main(["tune", "--controller", "lqir-dg", "--ants", "1"]) == 2
    assert main(["tune", "--controller", "lqir-dg", "--cost", "mse"]) == 2
    assert main(["tune", "--controller", "lqir-dg", "--rate", "30"]) == 2
    assert main(["tune", "--controller", "lqir-dg", "--scenario", "nope"]) == 2
    bad = tmp_path / "g.toml"
    bad.write_text("[tune]\ncontroller = 'lqir-dg'\n")
    assert main(["run", "regulation", "--gains", str(bad)]) == 2


def test_fast_model_search_is_reproducible_and_tracks_mujoco(tmp_path):
    """The compiled loop's cost of the winner agrees with the MuJoCo run of the same gains."""
    args = ["tune", "--controller", "lqir-dg", "--ants", "8", "--iterations", "6", "--duration", "10", "--seed", "5",
            "--confirm", "3"]
    assert main([*args, "--out", str(tmp_path / "a.toml")]) == 0
    assert main([*args, "--jobs", "2", "--out", str(tmp_path / "b.toml")]) == 0
    assert (tmp_path / "a.toml").read_bytes() == (tmp_path / "b.toml").read_bytes()
    doc = tomllib.loads((tmp_path / "a.toml").read_text())
    assert doc["tune"]["model"] == "fast"
    fast, twin = doc["confirm"]["fast"][0], doc["confirm"]["twin"][0]
    assert fast == pytest.approx(doc["tune"]["best_cost"]) and twin == pytest.approx(fast, rel=0.05)
    assert len(doc["confirm"]["fast"]) == 4  # the winner and 3 searched candidates
    # the recording: every finite-cost candidate, the best per iteration, the winner's MuJoCo run
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(str(tmp_path / "a.rrd")).store().stream().to_chunks():
        if not chunk.is_static:
            rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    assert rows["/cost/iterations/best"] == doc["tune"]["nit"] == 6
    assert 0 < rows["/cost/evaluations/candidate"] <= doc["tune"]["nfev"]
    assert rows["/best/regulation/angles/roll_deg"] == 500  # 10 s at 50 Hz
    assert main(["tune", "--controller", "pid", "--simulator", "fast"]) == 2  # the fast model is state feedback only


@pytest.mark.parametrize("controller", ["lqir-dg", "lqir", "lqr"])
def test_compiled_design_matches_the_scipy_designs(controller):
    """fastdesign (SDA, closed-form saddle gains) against control.game / control.lqr (scipy DARE)."""
    from quad3dof.control import designs, game, lqr
    from quad3dof.tuning import fastdesign
    from quad3dof.twin import model

    dm = designs.design_model(model.build("nominal"))
    period = 0.02
    disc = lqr.discrete if controller == "lqr" else lqr.augmented_discrete
    chans = [disc(ch, period) for ch in dm.channels]
    _, bounds = tune.space(controller)
    lo, hi = np.array(bounds).T
    rng = np.random.default_rng(7)
    feasible = infeasible = 0
    for i in range(60):
        x = lo + (hi - lo) * rng.random(len(lo))
        if controller == "lqir-dg" and i % 3 == 0:
            x[-1] = rng.uniform(1e-3, 0.15)  # R_d just above R: where the games turn infeasible
        w = tune.preset_from(controller, x)
        ref = []
        for (a, b), ch, q in zip(chans, dm.channels, (w.roll, w.pitch, w.yaw)):
            try:
                if controller == "lqir-dg":
                    k = game.dlqir_dg(a, b, q, w.r, w.r_d).K[0]
                elif controller == "lqir":
                    k = lqr.dlqir(ch, q, w.r, period)[0][0]
                else:
                    k = lqr.dlqr(ch, q, w.r, period)[0][0]
            except game.InfeasibleGame:
                ref = None
                break
            if np.max(np.abs(np.linalg.eigvals(a - b @ k[None, :]))) >= 1.0:
                ref = None
                break
            ref.append(k)
        got = fastdesign.gains(chans, [w.roll, w.pitch, w.yaw], w.r, w.r_d if controller == "lqir-dg" else None)
        assert (got is None) == (ref is None), (i, x)
        if ref is None:
            infeasible += 1
            continue
        feasible += 1
        ref = np.array(ref)
        assert np.max(np.abs(got - ref)) <= 1e-8 * np.max(np.abs(ref)), (i, x)
    assert feasible > 30
    if controller == "lqir-dg":
        assert infeasible > 3  # the refusals were exercised


def test_what_the_fast_model_lacks_is_refused_and_scenario_errors_are_not_refusals(tmp_path, capsys):
    """scenarios/faults.toml has faults: --simulator fast is bad input naming --simulator, the default
    falls back to MuJoCo; a duration that ends before the faults is the user's error (exit 2),
    not a search whose every candidate costs infinity."""
    out = str(tmp_path / "g.toml")
    base = ["tune", "--controller", "lqir", "--scenario", "faults", "--ants", "2", "--iterations", "1", "--confirm", "0",
            "--no-record", "--out", out]
    assert main([*base, "--simulator", "fast"]) == 2
    assert "--simulator: expected twin for scenario 'faults'" in capsys.readouterr().err
    assert main([*base, "--duration", "5"]) == 2
    assert "fault prop-damage" in capsys.readouterr().err and not (tmp_path / "g.toml").exists()
    assert main(base) == 0
    assert "need the MuJoCo twin" in capsys.readouterr().err
    assert tomllib.loads((tmp_path / "g.toml").read_text())["tune"]["model"] == "twin"
