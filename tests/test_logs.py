"""Reading the rig's logs (manifest, MAT, CSV), the window rule's stops, the rig's controller
chain against the commands it logged, and closed-loop re-runs."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

from quad3dof.cli import main
from quad3dof.control import rig_chain
from quad3dof.identification import compare, logs, manifest, windows
from quad3dof.core.errors import InputError

from support import SHARED, needs_shared

pytestmark = needs_shared

RIG = SHARED / "rig-data"


def test_every_shared_log_reads_with_physical_units():
    entries = manifest.load(RIG / "manifest.toml")
    assert len(entries) == 54
    read = manifest.read_all(RIG / "manifest.toml")
    for lg in read:
        assert np.all(np.isfinite(lg.attitude)) and np.all(np.diff(lg.t_s) > 0)
        assert np.abs(np.degrees(lg.attitude[:, :2])).max() < 90  # rad vs deg and signs converted
        if np.abs(np.degrees(lg.attitude[0, 1])) < 60:  # at -77 deg pitch tan(theta) = -4.3 mixes yaw bias in
            assert np.abs(np.degrees(lg.rate_bias)).max() < 5  # README: within +-3 deg/s
    film = [lg for lg in read if lg.source.endswith("data_film_1.mat")][0]
    assert film.sample_time_s == pytest.approx(0.0225)


def test_stops_are_left_out_of_the_window():
    lg = manifest.read_all(RIG / "manifest.toml", pattern="*OpenLoop/Pitch/Scenario_I.mat")[0]
    w = windows.select(lg)
    a, b = w.start, w.stop
    theta = np.degrees(lg.attitude[:, 1])
    assert theta[:a].max() < -55  # resting on the - stop before the motion (-56.8 deg)
    assert theta[a:b].max() < 44.8 - 0.5  # the window ends before the + stop (+44.8 deg)
    assert lg.t_s[a] > 5.0 and lg.t_s[b - 1] < 7.6  # first contact at 7.5 s (manifest note)
    assert w.ended_by == "stop pitch"


def test_rates_are_unfolded_near_the_parser_wrap():
    t = np.arange(200) * 0.02
    true_rate = np.radians(200.0) * np.ones((200, 3))  # 200 deg/s, beyond the +-180 fold
    angles = np.cumsum(true_rate, axis=0) * 0.02
    folded = (true_rate + np.pi) % (2 * np.pi) - np.pi
    out = logs.unfold_rates(folded, angles, 0.02, 2 * np.pi)
    np.testing.assert_allclose(out, true_rate)
    assert t.size == 200


def test_mat_to_csv_round_trip(tmp_path):
    src = RIG / "data" / "RCP" / "OpenLoop" / "Roll" / "Scenario_I.mat"
    out = tmp_path / "roll.csv"
    assert main(["convert", str(src), "--describe", str(RIG / "manifest.toml"), "--out", str(out)]) == 0
    via_csv = logs.read_csv(out, free=("roll",))
    direct = manifest.read_all(RIG / "manifest.toml", pattern="*OpenLoop/Roll/Scenario_I.mat")[0]
    np.testing.assert_allclose(via_csv.attitude[:, :2], direct.attitude[:, :2], atol=1e-8)
    np.testing.assert_allclose(via_csv.omega_rpm, direct.omega_rpm, rtol=1e-8)
    np.testing.assert_allclose(via_csv.t_s, direct.t_s)
    # without --describe, the manifest above the log describes it (also for an installed package)
    again = tmp_path / "again.csv"
    assert main(["convert", str(src), "--out", str(again)]) == 0
    assert again.read_bytes() == out.read_bytes()


def _one_entry_manifest(tmp_path, mat: dict, **over) -> object:
    scipy.io.savemat(tmp_path / "x.mat", mat)
    entry = {"file": "x.mat", "free": ["roll"], "sample_time_s": 0.02, "motors_on_s": 0.0,
             "angles": {"var": "A", "columns": [0, 1, 2], "unit": "deg", "sign": 1},
             "rates": {"var": "R", "columns": [0, 1, 2], "unit": "deg/s", "sign": 1},
             "omega": {"var": "W", "columns": [0, 1, 2, 3], "unit": "rad/s"}}
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(entry.get(k), dict):
            entry[k] = {**entry[k], **v}
        else:
            entry[k] = v
    return entry


GOOD = {"A": np.zeros((50, 3)), "R": np.zeros((50, 3)), "W": np.full((50, 4), 200.0)}


@pytest.mark.parametrize("mat,over,needle", [
    ({"R": GOOD["R"], "W": GOOD["W"]}, {}, "angles.var"),
    (GOOD, {"angles": {"unit": "grad"}}, "angles.unit"),
    (GOOD, {"rates": {"columns": [0, 1, 7]}}, "rates.columns"),
    (GOOD, {"omega": {"columns": [0, 1]}}, "omega.columns"),
    ({**GOOD, "A": np.vstack([np.zeros((10, 3)), np.full((1, 3), np.nan), np.zeros((39, 3))])}, {}, "row 10"),
    ({**GOOD, "R": np.zeros((40, 3))}, {}, "rates.var"),
    (GOOD, {"angles": {"sign": 2}}, "angles.sign"),
    (GOOD, {"free": ["rol"]}, "free"),
    (GOOD, {"rates": {"quantity": "quaternions"}}, "rates.quantity"),
    (GOOD, {"sample_time_s": -0.02}, "sample_time_s"),
])
def test_bad_mat_logs_name_the_field(tmp_path, mat, over, needle):
    entry = _one_entry_manifest(tmp_path, mat, **over)
    with pytest.raises(InputError) as err:
        logs.read_mat(entry, tmp_path)
    assert needle in str(err.value)


@pytest.mark.parametrize("text,needle", [
    ("", "empty"),
    ("t_s,phi_deg\n0,1\n", "theta_deg"),
    ("t_s,phi_deg,theta_deg,psi_deg,p_dps,q_dps,r_dps,omega1_rpm,omega2_rpm,omega3_rpm,omega4_rpm\n", "data row"),
    ("t_s,phi_deg,theta_deg,psi_deg,p_dps,q_dps,r_dps,omega1_rpm,omega2_rpm,omega3_rpm,omega4_rpm\n"
     "0,1,2,3,4,5,6,7,8,9,10\n0,1,2,3,4,5,6,7,8,9,10\n", "row 3"),
    ("t_s,phi_deg,theta_deg,psi_deg,p_dps,q_dps,r_dps,omega1_rpm,omega2_rpm,omega3_rpm,omega4_rpm\n"
     "0,1,2,3,4,5,6,7,8,9,nan\n", "omega4_rpm"),
    ("t_s,phi_deg,theta_deg,psi_deg,p_dps,q_dps,r_dps,omega1_rpm,omega2_rpm,omega3_rpm,omega4_rpm\n"
     "0,1,2,3,4,5,6,7,8,9\n", "row 2"),
])
def test_bad_csv_logs_exit_2_naming_the_row_or_column(tmp_path, text, needle, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    assert main(["identify", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "bad.csv" in err[0]


@pytest.mark.parametrize("pattern", ["*pitch_LIDG.mat", "*pitch_LQR1.mat"])
def test_rig_chain_reproduces_the_logged_rotor_commands(pattern):
    """Fed the logged attitude and (biased) Euler rates, the rig's controller chain built from
    the manifest gives the rotor commands the rig logged (the runs that pin the chain down)."""
    lg = manifest.read_all(RIG / "manifest.toml", pattern=pattern)[0]
    assert rig_chain.supported(lg.description) is None
    chain = rig_chain.RigChain(lg.description, lg.sample_time_s, lg.motors_on_s)
    ref = rig_chain.reference_rad(lg.description, lg.t_s)
    cmds = np.array([chain.command(k, np.concatenate([lg.attitude[k], lg.rates[k] + lg.rate_bias]), ref[k])[0]
                     for k in range(len(lg.t_s))])
    on = lg.t_s > lg.motors_on_s + 0.5
    assert np.percentile(np.abs(cmds[on] - lg.omega_rpm[on]), 99) < 1.0  # rpm


def test_closed_loop_rerun_tracks_the_logged_square_wave():
    """test4.mat logs its +-20 deg square reference; the shipped twin under the rig's chain
    follows the same plateaus (RMS of both within 40 % of each other)."""
    lg = manifest.read_all(RIG / "manifest.toml", pattern="*Roll_Pitch/test4.mat")[0]
    scores, skipped, runs = compare.closed_loop_runs([lg])
    assert not skipped and scores[0].status == "completed"
    assert runs[0].first_row == compare.motors_on_row(lg)
    for axis in ("roll", "pitch"):
        assert scores[0].rms_twin_deg[axis] == pytest.approx(scores[0].rms_log_deg[axis], rel=0.4)
        assert scores[0].rms_log_deg[axis] > 10.0


def test_game_disturbance_run_replays_the_disturbance_player():
    """LQIDG_d_1: the rig added d = K_d . x_a to u.  The chain's u is (K + K_d) . x_a with the
    manifest's gains, and the manifest's K_d is K R / R_d of its weights (R = 1)."""
    lg = manifest.read_all(RIG / "manifest.toml", pattern="*Roll_Pitch/LQIDG_d_1.mat")[0]
    c = lg.description["controller"]
    assert rig_chain.supported(lg.description) is None
    r_d = 10.0 ** c["weights_log10"][-1]
    for axis in ("roll", "pitch"):
        k, kd = np.array(c[f"gains_{axis}"][:3]), np.array(c[f"disturbance_gains_{axis}"][:3])
        assert kd == pytest.approx(k / r_d, rel=2e-3)
    chain = rig_chain.RigChain(lg.description, 0.02, 0.0)
    y = np.array([0.01, -0.02, 0.0, 0.03, 0.01, 0.0])  # small: no saturation
    _, u = chain.command(0, y, np.zeros(3))
    for i, axis in enumerate(("roll", "pitch")):
        k = np.array(c[f"gains_{axis}"][:2]) + np.array(c[f"disturbance_gains_{axis}"][:2])
        assert u[i] == pytest.approx(k[0] * -y[i] + k[1] * -y[3 + i], rel=1e-12)
    # a game disturbance without gains in its entry is replayed with the set-B gains
    other = manifest.read_all(RIG / "manifest.toml", pattern="*Roll_Pitch/LQIR_d_1.mat")[0]
    assert rig_chain.supported(other.description) is None


def test_row_spacing_the_physics_step_does_not_divide_gets_a_step_that_does():
    assert compare.physics_step_for(0.0225, 0.001) == pytest.approx(0.0225 / 23)
    assert compare.physics_step_for(0.02, 0.001) == pytest.approx(0.001)
    assert compare.physics_step_for(0.0225, 0.001) <= 0.001
