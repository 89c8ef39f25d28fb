"""CLI end to end: exit codes, outputs, recordings read back, CSV round trip, replay."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader
from scipy.integrate import solve_ivp

from quad3dof.cli import main
from quad3dof.twin import logio

from support import SHARED, needs_shared


def _run(tmp_path, *args):
    return main(["run", "regulation", "--out", str(tmp_path), *args])


def test_regulation_passes_and_writes_three_files(tmp_path, capsys):
    assert _run(tmp_path) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["regulation.csv", "regulation.json", "regulation.rrd"]
    summary = json.loads((tmp_path / "regulation.json").read_text())
    assert summary["status"] == "passed"
    assert summary["settings"]["seed"] == 1 and summary["versions"]["mujoco"]
    for axis in ("roll", "pitch", "yaw"):
        assert summary["metrics"]["final_error_deg"][axis] < 0.5
    # the initial offset alone gives the peak error
    assert summary["metrics"]["peak_error_deg"]["roll"] == pytest.approx(10.0, abs=0.5)


def test_failed_criteria_exit_1(tmp_path):
    assert _run(tmp_path, "--duration", "1.0", "--no-record") == 1  # 1 s is too short to settle
    assert json.loads((tmp_path / "regulation.json").read_text())["status"] == "failed"
    assert not (tmp_path / "regulation.rrd").exists()


def _entity_rows(path: Path) -> Counter:
    rows = Counter()
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        if not chunk.is_static:
            rows[str(chunk.entity_path)] += chunk.num_rows
    return rows


def test_recording_holds_the_series(tmp_path):
    assert _run(tmp_path, "--duration", "2.0") == 1
    rows = _entity_rows(tmp_path / "regulation.rrd")
    n = 100  # 2 s at 50 Hz
    for path in ("/angles/roll_deg", "/angles/pitch_ref_deg", "/angles/yaw_measured_deg", "/rates/q_dps",
                 "/rotors/omega1_cmd_rpm",
                 "/rotors/omega4_actual_rpm", "/torques/u_yaw_nm", "/rig/quad", "/rig/rotor3", "/rig/yaw_ring"):
        assert rows[path] == n, (path, rows[path])
    static = {str(c.entity_path) for c in RrdReader(str(tmp_path / "regulation.rrd")).store().stream().to_chunks()
              if c.is_static}
    assert "/rig/quad/arm1" in static and "/rig/rotor2/disc2" in static


def _static_colour(path: Path, entity: str) -> tuple[int, int, int, int]:
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        if chunk.is_static and str(chunk.entity_path) == entity:
            rb = chunk.to_record_batch()
            names = [n for n in rb.schema.names if n.endswith("SeriesLines:colors")]
            if names:
                rgba = int(rb.column(names[0]).to_pylist()[0][0])
                return rgba >> 24, (rgba >> 16) & 255, (rgba >> 8) & 255, rgba & 255
    raise AssertionError(f"no line colour logged for {entity}")


def _hue_gap(a: float, b: float) -> float:
    return min(abs(a - b), 1.0 - abs(a - b))  # hue is an angle: red sits at both ends


def test_a_run_recording_draws_one_colour_per_axis(tmp_path):
    """True, AHRS and reference of an axis share its hue (the AHRS lighter, the reference darker);
    the three axes differ; a chattering rotor command is drawn faint (cli/recording/layout.py)."""
    import colorsys

    from quad3dof.cli.recording import layout

    assert _run(tmp_path, "--duration", "0.2") == 1
    rrd = tmp_path / "regulation.rrd"
    hues = {}
    for axis in ("roll", "pitch", "yaw"):
        true, meas, ref = (_static_colour(rrd, f"/angles/{axis}_{k}") for k in ("deg", "measured_deg", "ref_deg"))
        h = [colorsys.rgb_to_hls(*(v / 255 for v in c[:3])) for c in (true, meas, ref)]
        assert _hue_gap(h[0][0], h[1][0]) < 0.02 and _hue_gap(h[0][0], h[2][0]) < 0.02, (axis, h)  # one hue
        assert h[1][1] > h[0][1] > h[2][1], (axis, h)  # AHRS lighter, reference darker
        hues[axis] = h[0][0]
    assert min(_hue_gap(a, b) for a, b in itertools.combinations(hues.values(), 2)) > 0.1, hues
    t = np.arange(500)
    assert layout.rotor_rgba((255, 127, 14), 3000 + 400 * (t % 2))[3] == layout.CHATTER_ALPHA
    assert len(layout.rotor_rgba((255, 127, 14), 3000 + 400 * np.sin(t / 50))) == 3


def test_csv_round_trip(tmp_path):
    assert _run(tmp_path, "--duration", "2.0", "--no-record") == 1
    log = logio.read_csv(tmp_path / "regulation.csv")
    assert len(log.t_s) == 100 and log.sample_time_s == pytest.approx(0.02)
    text = (tmp_path / "regulation.csv").read_text()
    again = tmp_path / "again.csv"
    from quad3dof.core.outputs import write_text
    write_text(again, text)
    assert logio.read_csv(again).attitude.tolist() == log.attitude.tolist()
    assert abs(np.degrees(log.attitude[0, 0]) - 10.0) < 0.3  # first row: 10 deg roll plus AHRS noise
    assert log.ref is not None and np.all(log.ref == 0)


def test_same_seed_same_csv_bytes(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", "regulation", "--out", str(a), "--duration", "3", "--no-record", "--seed", "4"]) == 1
    assert main(["run", "regulation", "--out", str(b), "--duration", "3", "--no-record", "--seed", "4"]) == 1
    assert (a / "regulation.csv").read_bytes() == (b / "regulation.csv").read_bytes()


@pytest.mark.parametrize("argv,needle", [
    (["run", "nope"], "scenario"),
    (["run", "regulation", "--controller", "foo"], "controller"),
    (["run", "regulation", "--variant", "heavy"], "--variant"),
    (["run", "regulation", "--rate", "30"], "1000 Hz"),
    (["run", "regulation", "--duration", "-2"], "--duration"),
    (["run", "regulation", "--duration", "abc"], "--duration"),
    (["run", "regulation", "--seed", "-1"], "--seed"),
    (["run", "regulation", "--model", "/nonexistent/quad.xml"], "quad.xml"),
    (["replay", "/nonexistent/log.csv"], "log.csv"),
    (["model", "--variant", "nope"], "--variant"),
])
def test_bad_input_exit_2_one_line(argv, needle, tmp_path):
    out = subprocess.run([sys.executable, "-m", "quad3dof", *argv, *(["--out", str(tmp_path)] if argv[0] == "run" else [])],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in out.stderr
    assert not any(tmp_path.glob("*.csv")) and not any(tmp_path.glob("*.json"))


def test_bad_scenario_keys_name_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nduration_s = 1.0\n[initial]\nattitude_deg = [1, 2]\n')
    assert main(["run", str(bad), "--out", str(tmp_path)]) == 2
    assert "initial.attitude_deg" in capsys.readouterr().err
    bad.write_text('name = "x"\nduration_s = 1.0\nspeed = 3\n')
    assert main(["run", str(bad), "--out", str(tmp_path)]) == 2
    assert "speed" in capsys.readouterr().err


# --- replay against an independent rigid-body integration ---------------------------------

IXX, IYY, IZZ, IXZ, I_ROTOR, B, D, DCG = 0.02839, 0.03066, 0.0439, 6.87e-7, 4.4398e-5, 3.13e-5, 3.2e-6, 0.2
TENSOR = np.array([[IXX, 0, -IXZ], [0, IYY, 0], [-IXZ, 0, IZZ]])


def _rigid_body(omega_rpm, x0, t_eval):
    """Euler's equations with rotor momentum and ZYX kinematics (eq. 9), by scipy's RK45."""
    w = np.asarray(omega_rpm) * np.pi / 30
    o2 = w**2
    tau = np.array([B * DCG * (o2[1] - o2[3]), B * DCG * (o2[0] - o2[2]), D * (o2[0] - o2[1] + o2[2] - o2[3])])
    h = -I_ROTOR * (w[0] - w[1] + w[2] - w[3]) * np.array([0, 0, 1.0])

    def f(t, x):
        phi, th = x[0], x[1]
        om = x[3:]
        p, q, r = om
        e = [p + (q * np.sin(phi) + r * np.cos(phi)) * np.tan(th), q * np.cos(phi) - r * np.sin(phi),
             (q * np.sin(phi) + r * np.cos(phi)) / np.cos(th)]
        return np.concatenate([e, np.linalg.solve(TENSOR, tau - np.cross(om, TENSOR @ om + h))])

    return solve_ivp(f, (0, t_eval[-1]), x0, t_eval=t_eval, rtol=1e-10, atol=1e-12).y.T


def test_replay_on_ideal_reproduces_a_rigid_body(tmp_path):
    t = np.arange(150) * 0.01
    omega = [2100.0, 2080.0, 2000.0, 2020.0]  # gentle: stays far from gimbal lock
    x0 = np.array([np.radians(5.0), np.radians(-3.0), np.radians(10.0), 0.1, -0.05, 0.2])
    truth = _rigid_body(omega, x0, t)
    rows = ["t_s,phi_deg,theta_deg,psi_deg,p_dps,q_dps,r_dps,omega1_rpm,omega2_rpm,omega3_rpm,omega4_rpm"]
    for k in range(len(t)):
        d = np.degrees(truth[k])
        rows.append(",".join(f"{v:.10g}" for v in (t[k], *d, *omega)))
    log = tmp_path / "rigid.csv"
    log.write_text("\n".join(rows) + "\n")
    assert main(["replay", str(log), "--variant", "ideal", "--out", str(tmp_path / "out")]) == 0
    twin = logio.read_csv(tmp_path / "out" / "rigid.csv")
    diff = twin.attitude - truth[:, :3]
    diff[:, 2] = (diff[:, 2] + np.pi) % (2 * np.pi) - np.pi  # the CSV's yaw is wrapped like an AHRS
    err = np.degrees(np.abs(diff)).max()
    # deg, over 1.5 s and a 5+ deg excursion; the error is the integrator's (first order in the
    # timestep: 0.048 deg at 1 ms, 0.0097 deg at 0.2 ms), not the model's
    assert err < 0.08, err
    assert np.degrees(np.abs(truth[-1, :3] - truth[0, :3])).max() > 5.0
    summary = json.loads((tmp_path / "out" / "rigid.json").read_text())
    assert max(summary["metrics"]["rmse_twin_vs_log_deg"].values()) < 0.05
    assert (tmp_path / "out" / "rigid.rrd").exists()


@needs_shared
def test_replay_of_sample_log_runs(tmp_path):
    src = SHARED / "logs" / "sample" / "I_roll.csv"
    assert main(["replay", str(src), "--variant", "roll", "--out", str(tmp_path), "--no-record"]) == 0
    assert logio.read_csv(tmp_path / "I_roll.csv").t_s.shape == logio.read_csv(src).t_s.shape


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    from quad3dof.core.outputs import atomic_path

    target = tmp_path / "x.csv"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half a file")
            raise RuntimeError("crash while writing")
    assert list(tmp_path.iterdir()) == []


def test_recording_has_a_blueprint_and_a_fixed_id(tmp_path):
    assert _run(tmp_path, "--duration", "1.0") == 1
    reader = RrdReader(str(tmp_path / "regulation.rrd"))
    assert reader.blueprints()
    from quad3dof.cli.recording import recording_id
    summary = json.loads((tmp_path / "regulation.json").read_text())
    assert reader.recordings()[0].recording_id == recording_id("regulation", 1, summary["settings"])
    assert summary["recording_id"] == reader.recordings()[0].recording_id
