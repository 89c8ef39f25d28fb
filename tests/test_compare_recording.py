"""What `quad3dof compare --out DIR` writes for a person to look at: the recording (per log each
axis log against twin, the error, the rotor commands, the twin's rig and the log's ghost) and
one PNG per log; checked against MuJoCo's own kinematics and an independent PNG decoder."""

from __future__ import annotations

import io
import json

import mujoco
import numpy as np
import pytest
from PIL import Image

from quad3dof.cli import plots, recording, traces
from quad3dof.identification import compare, manifest
from quad3dof.twin import variants
from quad3dof.twin.model import AXES
from quad3dof.twin.units import wxyz_to_xyzw

from support import SHARED, needs_shared, rig

MANIFEST = SHARED / "rig-data" / "manifest.toml"
#: a closed-loop log with all three axes free and its own rotor commands (1501 rows of 20 ms)
CLOSED = "*Roll-Pitch-Yaw/3DOF_LQIDG.mat"


def _mujoco_quats(m: mujoco.MjModel, attitude_rad: np.ndarray, body: str) -> np.ndarray:
    """The body's world quaternion (xyzw) per row, from MuJoCo's forward kinematics."""
    d = mujoco.MjData(m)
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
    out = []
    for row in attitude_rad:
        for i, axis in enumerate(AXES):
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, axis)]] = row[i]
        mujoco.mj_kinematics(m, d)
        out.append(wxyz_to_xyzw(d.xquat[bid]))
    return np.array(out)


def _same_rotation(q1: np.ndarray, q2: np.ndarray) -> float:
    """Largest 1 - |q1 . q2| over rows (0: the same rotations; q and -q are one)."""
    return float(np.max(1.0 - np.abs(np.sum(q1 * q2, axis=1))))


def test_rig_poses_are_mujocos_forward_kinematics():
    m = rig().model
    att = np.random.default_rng(7).uniform(-1.0, 1.0, (20, 3)) * np.array([0.6, 0.7, 3.0])
    poses = recording.rig_poses(m, att)
    d = mujoco.MjData(m)
    for k, row in enumerate(att):
        for i, axis in enumerate(AXES):
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, axis)]] = row[i]
        mujoco.mj_kinematics(m, d)
        for j, body in enumerate(recording.COMPARE_BODIES):
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
            np.testing.assert_allclose(poses[k, j, :3], d.xpos[bid], atol=1e-12)
            assert _same_rotation(poses[k, j, None, 3:], wxyz_to_xyzw(d.xquat[bid])[None]) < 1e-12


@pytest.fixture(scope="module")
def closed_loop_out(tmp_path_factory):
    from quad3dof.cli import main

    out = tmp_path_factory.mktemp("compare")
    argv = ["compare", "--manifest", str(MANIFEST), "--params", str(variants.IDENTIFIED_PATH), "--kind",
            "closed-loop", "--match", CLOSED, "--out", str(out)]
    assert main(argv) == 0
    return out


def _chunks(path):
    from rerun.chunk import RrdReader

    by_path: dict[str, list] = {}
    for c in RrdReader(str(path)).store().stream().to_chunks():
        by_path.setdefault(str(c.entity_path), []).append(c)
    return by_path


def _column(chunks: list, name: str) -> np.ndarray:
    """A temporal component's values, in time order (the chunks of one entity)."""
    rows = []
    for c in chunks:
        if c.is_static:
            continue
        rb = c.to_record_batch()
        if name in rb.schema.names:
            t = rb.column("rig_log_time").to_numpy()
            rows += [(ti, v) for ti, v in zip(t, rb.column(name).to_pylist())]
    rows.sort(key=lambda r: r[0])
    return np.array([np.asarray(v, dtype=float).ravel() for _, v in rows])


@needs_shared
def test_closed_loop_compare_records_axes_error_rotors_and_both_rigs(closed_loop_out):
    chunks = _chunks(closed_loop_out / "compare.rrd")
    root = "/compare/log00"
    for axis in AXES:
        assert {f"{root}/angles/{axis}_log_deg", f"{root}/angles/{axis}_twin_deg", f"{root}/error/{axis}_deg"} \
            <= set(chunks)
    for i in range(1, 5):  # the twin's own commands, and the log's beside them
        assert {f"{root}/rotors/omega{i}_twin_rpm", f"{root}/rotors/omega{i}_log_rpm"} <= set(chunks)
    for rig_root in ("rig", "log_rig"):
        for body in recording.COMPARE_BODIES:
            assert f"{root}/{rig_root}/{body}" in chunks and f"{root}/{rig_root}/{body}/mesh" in chunks

    # the ghost is the logged attitude and the twin's rig the twin's: MuJoCo's kinematics of each
    lg = manifest.read_all(MANIFEST, kind="closed-loop", pattern=CLOSED)[0]
    log_deg = _column(chunks[f"{root}/angles/roll_log_deg"], "Scalars:scalars")[:, 0]
    n = len(log_deg)
    k_on = compare.motors_on_row(lg)  # the re-run starts at motors-on
    assert k_on > 0 and n == len(lg.t_s) - k_on  # the re-run completed: every row from there shown
    att = lg.attitude[k_on:]
    np.testing.assert_allclose(log_deg, np.degrees(att[:, 0]), atol=1e-9)
    twin_rad = np.radians(np.stack([_column(chunks[f"{root}/angles/{a}_twin_deg"], "Scalars:scalars")[:, 0]
                                    for a in AXES], axis=1))
    m = rig().model
    rows = np.arange(0, n, 97)
    ghost = _column(chunks[f"{root}/log_rig/quad"], "Transform3D:quaternion")
    twin = _column(chunks[f"{root}/rig/quad"], "Transform3D:quaternion")
    assert _same_rotation(ghost[rows], _mujoco_quats(m, att[rows], "quad")) < 1e-6  # float32 in the file
    assert _same_rotation(twin[rows], _mujoco_quats(m, twin_rad[rows], "quad")) < 1e-6
    assert _same_rotation(ghost[rows], twin[rows]) > 1e-4  # two bodies that move apart

    summary = json.loads((closed_loop_out / "compare.json").read_text())
    assert summary["png"] == {lg.source: "png/Calibration_LQIDG_Roll-Pitch-Yaw_3DOF_LQIDG.png"}


def _pixels(png: bytes) -> np.ndarray:
    img = Image.open(io.BytesIO(png))
    assert img.mode == "RGB"
    return np.asarray(img)


def _share(px: np.ndarray, rgb, tol: int = 40) -> float:
    """The share of pixels within tol of a colour."""
    return float(np.mean(np.all(np.abs(px.astype(int) - np.array(rgb)) <= tol, axis=-1)))


@needs_shared
def test_the_compare_png_is_the_page_a_person_reads_and_the_same_bytes_twice(closed_loop_out):
    path = closed_loop_out / "png" / "Calibration_LQIDG_Roll-Pitch-Yaw_3DOF_LQIDG.png"
    px = _pixels(path.read_bytes())
    assert px.shape == (plots.PAGE_SIZE[1], plots.PAGE_SIZE[0], 3)
    assert 0.02 < 1.0 - _share(px, (255, 255, 255), tol=8) < 0.6  # drawn on, not painted over
    for rgb in (traces.LOG_RGB, *traces.AXIS_RGB.values(), *traces.ROTOR_RGB):
        assert _share(px, rgb, tol=30) > 2e-4, rgb  # the log, each axis's twin, each rotor
    # the same trace drawn again: the same bytes
    lg = manifest.read_all(MANIFEST, kind="closed-loop", pattern=CLOSED)[0]
    t = lg.t_s - lg.t_s[0]
    tr = traces.CompareTrace(name="x", title="x.mat", source="x.mat", kind="closed loop", model="twin",
                             free=lg.free, t_s=t, start_s=0.0, log_rad=lg.attitude, model_rad=0.9 * lg.attitude,
                             log_rotor_rpm=lg.omega_rpm, model_rotor_rpm=lg.omega_rpm + 50.0, motors_on_s=5.0,
                             fit_percent={}, rmse_deg={})
    assert plots.compare_png(tr) == plots.compare_png(tr)


def _panel_rows(k: int) -> slice:
    """Pixel rows inside panel k (0 roll, 1 pitch, 2 yaw, 3 error, 4 rotors)."""
    top = plots._TOP + k * (plots._CAPTION + plots._PANEL) + plots._CAPTION
    return slice(top + 2, top + plots._PANEL - 2)


def test_a_png_puts_each_series_in_its_panel_and_says_a_locked_axis_is_locked():
    """A pitch-only log: black and green in the pitch panel, no red (roll) anywhere in the plots,
    the error (twin - log = +1 deg) a flat green line in the error panel at the height of 1."""
    n = 400
    t = np.arange(n) * 0.02
    log = np.zeros((n, 3))
    log[:, 1] = np.radians(10.0 * np.sin(t))
    model = log.copy()
    model[:, 1] += np.radians(1.0)
    tr = traces.CompareTrace(name="p", title="Pitch/p.mat", source="p.mat", kind="open loop", model="twin",
                             free=("pitch",), t_s=t, start_s=3.0, log_rad=log, model_rad=model,
                             log_rotor_rpm=np.full((n, 4), 2000.0), model_rotor_rpm=None, motors_on_s=None,
                             fit_percent={"pitch": 90.0}, rmse_deg={"pitch": 1.0})
    px = _pixels(plots.compare_png(tr))
    inner = slice(plots._LEFT + 2, plots.PAGE_SIZE[0] - plots._RIGHT - 2)
    green, red = traces.AXIS_RGB["pitch"], traces.AXIS_RGB["roll"]
    assert _share(px[_panel_rows(1), inner], traces.LOG_RGB) > 5e-3 and _share(px[_panel_rows(1), inner], green) > 2e-3
    assert _share(px[_panel_rows(0), inner], green) == 0.0 and _share(px[:, inner], red, tol=20) == 0.0
    assert _share(px[_panel_rows(0), inner], (120, 120, 120), tol=30) > 0  # "roll is locked on this log"
    # the error panel: y spans 1 +- 0.25 deg (the minimum span, padded 6 %), so the flat line sits mid-panel
    err = px[_panel_rows(3), inner]
    rows_with_green = np.flatnonzero(np.mean(np.all(np.abs(err.astype(int) - green) <= 40, axis=-1), axis=1) > 0.5)
    middle = (plots._PANEL - 4) / 2
    assert len(rows_with_green) and abs(rows_with_green.mean() - middle) < 3


def test_png_bytes_decode_to_the_same_pixels():
    rgb = np.random.default_rng(3).integers(0, 256, (37, 53, 3), dtype=np.uint8)
    assert np.array_equal(_pixels(plots.png_bytes(rgb)), rgb)


def test_the_envelope_keeps_every_columns_extremes_and_the_ends():
    xs = np.linspace(0.0, 99.0, 5000)
    ys = np.sin(xs * 3.1) * 40 + np.random.default_rng(1).normal(0, 3, len(xs))
    pts = plots._envelope(xs, ys)
    assert len(pts) < len(xs) / 5 and pts[0, 0] == xs[0] and pts[-1, 0] == xs[-1]
    col = np.floor(xs - xs[0]).astype(int)
    kept = np.floor(pts[:, 0] - xs[0]).astype(int)
    for c in range(col.max() + 1):
        assert ys[col == c].min() == pts[kept == c, 1].min() and ys[col == c].max() == pts[kept == c, 1].max()


def test_nice_ticks_are_round_and_inside():
    assert plots.nice_ticks(-1.3, 7.9) == [0.0, 2.0, 4.0, 6.0]
    assert plots.nice_ticks(0.0, 0.6, 9) == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert plots.nice_ticks(2380.0, 3420.0) == [2400.0, 2600.0, 2800.0, 3000.0, 3200.0, 3400.0]


def test_trace_names_are_file_safe_and_unique():
    assert traces._stem("../m.toml: data/RCP/OpenLoop/Pitch/Scenario_I.mat") == "RCP_OpenLoop_Pitch_Scenario_I"
    assert traces._stem("/tmp/some dir/my log.csv") == "my_log"
    assert traces._unique(["a", "b", "a", "a"]) == ["a", "b", "a_2", "a_3"]
