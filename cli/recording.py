"""Rerun recordings of runs (an entry-point module: only the CLI imports it).

Rerun is a sink: the run is simulated first, then whole series are sent with
`send_columns` on a sim-time timeline ("sim_time").  Series names carry their unit, as the
CSV columns do, so that the plot legends show it.  Layout:

    rig/<body>            world pose per tick (Transform3D), meshes static below it
    log_rig/quad          (replays) the logged attitude as a ghost of the body
    angles/<axis>[_ref | _measured | _log]_deg
    rates/<p|q|r>[_measured | _log]_dps
    rotors/omega<i>_cmd_rpm, rotors/omega<i>_actual_rpm
    torques/u_<axis>_nm, disturbance/torque_<axis>_nm, disturbance/rotor<i>_rpm
    faults/<name> (1 inside the fault's window), fault_evidence/<name> (text)

A compare's recording (`write_compare`) holds one tab per log under compare/logNN/: angles,
error, rotors, and the rig twice (rig/<body>: the model's attitude; log_rig/<body>: the logged
one, a grey ghost), on the "rig_log_time" timeline.

`LiveStream` sends the same entities to a running viewer while the run goes (`quad3dof run
--connect`): the loop's observer hands it the rows, and it sends the new ones in one batch
per entity every `LIVE_BATCH_S` of wall time; the .rrd is written at the end as without it.

Reproducible content: the recording id is derived from the run's name, seed and settings
(equal runs, equal ids; runs that differ in anything, e.g. two cells of a comparison run
in parallel, different ids); Rerun's wall-clock `log_time` timeline is switched off, so
the data holds only sim-time; blueprint views get ids derived from the recording id.
What still differs between two equal runs is Rerun's own bookkeeping: chunk and row ids
(time-based TUIDs), the blueprint store's id and the blueprint's `log_time`.
`tests/test_reproducible.py` compares the content with those excluded.
"""

from __future__ import annotations

import dataclasses
import json
import socket
import time
import urllib.parse
import uuid
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from quad3dof.cli.traces import AXIS_COLOUR, AXIS_RGB, LOG_ROTOR_RGB, LOG_RGB, ROTOR_COLOUR, ROTOR_RGB
from quad3dof.twin import meshes
from quad3dof.core.errors import InputError
from quad3dof.twin.loop import RECORDED_BODIES, LiveRows, Trajectory
from quad3dof.twin.model import AXES, Rig, build as build_rig
from quad3dof.core.outputs import atomic_path
from quad3dof.twin.units import DEG_PER_RAD, wxyz_to_xyzw

TIMELINE = "sim_time"
_RATES = ("p", "q", "r")
#: wall time between two live batches [s]
LIVE_BATCH_S = 0.25
#: how long connecting to a viewer, and flushing to it at the end, may take [s]
LIVE_TIMEOUT_S = 5.0


def _mix(rgb, toward: int, share: float) -> tuple[int, int, int]:
    """rgb moved `share` of the way to grey level `toward` (255 white, 0 black)."""
    red, green, blue = (int(round(c + (toward - c) * share)) for c in rgb)
    return red, green, blue


def _series_styles(rec: rr.RecordingStream, free: tuple[str, ...], replay: bool) -> None:
    """One colour per axis (and per rotor); what a line is by its weight and shade: the twin
    wide in the axis's colour, the AHRS reading light and thin, the reference dark, a log black."""
    for i, axis in enumerate(AXES):
        rgb = AXIS_RGB[axis]
        if axis in free:
            _series_style(rec, f"angles/{axis}_deg", rgb, 2.5, f"{axis} twin")
            _series_style(rec, f"angles/{axis}_measured_deg", _mix(rgb, 255, 0.55), 1.0, f"{axis} AHRS")
            if replay:
                _series_style(rec, f"angles/{axis}_log_deg", LOG_RGB, 1.5, f"{axis} log")
            else:
                _series_style(rec, f"angles/{axis}_ref_deg", _mix(rgb, 0, 0.5), 1.5, f"{axis} reference")
                _series_style(rec, f"torques/u_{axis}_nm", rgb, 1.5, f"{axis} torque")
                _series_style(rec, f"disturbance/torque_{axis}_nm", rgb, 1.5, f"{axis} torque")
        rate = _RATES[i]
        _series_style(rec, f"rates/{rate}_dps", rgb, 2.0, f"{rate} ({axis}) twin")
        _series_style(rec, f"rates/{rate}_measured_dps", _mix(rgb, 255, 0.55), 1.0, f"{rate} ({axis}) AHRS")
        if replay:
            _series_style(rec, f"rates/{rate}_log_dps", LOG_RGB, 1.0, f"{rate} log")
    for i, rgb in enumerate(ROTOR_RGB):
        _series_style(rec, f"rotors/omega{i + 1}_actual_rpm", rgb, 2.0, f"rotor {i + 1} speed")
        _series_style(rec, f"rotors/omega{i + 1}_cmd_rpm", (*rgb, 120), 1.0, f"rotor {i + 1} command")
        if not replay:
            _series_style(rec, f"disturbance/rotor{i + 1}_rpm", rgb, 1.5, f"rotor {i + 1} [rpm]")


def _blueprint(free: tuple[str, ...], replay: bool, faults: bool = False) -> rrb.Blueprint:
    """The rig beside one plot per free axis's angle (the series told apart in the title, no
    legend over the data), and the rates, rotors, torques, disturbances and faults in tabs."""
    quiet = rrb.PlotLegend(visible=False)
    what = "twin (wide), AHRS (light), log (black)" if replay else "twin (wide), AHRS (light), reference (dark)"
    angles = [rrb.TimeSeriesView(origin="angles", name=f"{axis} [deg]: {what}", plot_legend=quiet,
                                 contents=[f"angles/{axis}_deg", f"angles/{axis}_measured_deg",
                                           f"angles/{axis}_{'log' if replay else 'ref'}_deg"])
              for axis in AXES if axis in free]
    rotor_names = ", ".join(f"{i + 1} {c}" for i, c in enumerate(ROTOR_COLOUR))
    axes = ", ".join(f"{a} {AXIS_COLOUR[a]}" for a in AXES)
    tabs = [rrb.TimeSeriesView(origin="rates", name=f"rates [deg/s]: p, q, r; {axes}; AHRS light", plot_legend=quiet),
            rrb.TimeSeriesView(origin="rotors", name=f"rotor speeds [rpm]: {rotor_names}; speed wide, command faint",
                               plot_legend=quiet)]
    if not replay:
        tabs.append(rrb.TimeSeriesView(origin="torques", name=f"control torques [N m]: {axes}", plot_legend=quiet))
        tabs.append(rrb.TimeSeriesView(origin="disturbance", name=f"disturbances: torques [N m] {axes}; rotors [rpm] "
                                       f"{rotor_names}", plot_legend=quiet))
    if faults:
        tabs.append(rrb.TimeSeriesView(origin="faults", name="faults (1 = window open)"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Spatial3DView(origin="/", contents=["rig/**", "log_rig/**"], name="rig"),
                                        rrb.Vertical(*angles, rrb.Tabs(*tabs, active_tab=0)), column_shares=[2, 3]),
                         collapse_panels=True)


def _scalars(rec: rr.RecordingStream, path: str, times: rr.TimeColumn, values: npt.ArrayLike) -> None:
    rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def _log_meshes(rec: rr.RecordingStream, rig: Rig, root: str, bodies, alpha: float | None = None) -> None:
    for m in meshes.rig_meshes(rig.model):
        if m.body not in bodies:
            continue
        rgba = np.array(m.rgba)
        if alpha is not None:
            rgba[3] = alpha
        rec.log(f"{root}/{m.body}/{m.name}",
                rr.Mesh3D(vertex_positions=m.vertices, triangle_indices=m.faces,
                          albedo_factor=(rgba * 255).astype(np.uint8)), static=True)


def recording_id(name: str, seed: int, settings: dict | None = None) -> str:
    """A deterministic recording id for a run: same name, seed and settings, same id; any
    difference in the settings (controller, variant, duration, perturbation, ...) another id."""
    key = f"quad3dof/{name}/{seed}"
    if settings is not None:
        key += "/" + json.dumps(settings, sort_keys=True, default=str)
    return str(uuid.uuid5(uuid.NAMESPACE_URL, key))


def _stream(rid: str) -> rr.RecordingStream:
    """A recording stream with the given id and no wall-clock timeline."""
    rec = rr.RecordingStream("quad3dof", recording_id=rid, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def _provenance(rec: rr.RecordingStream, settings: dict | None, versions: dict | None) -> None:
    """The settings (with the seed) and the software versions that made the recording, as a
    static JSON text at "provenance"."""
    if settings is not None or versions is not None:
        text = json.dumps({"settings": settings, "versions": versions}, indent=2, sort_keys=True, default=str)
        rec.log("provenance", rr.TextDocument(text), static=True)


def _send_blueprint(rec: rr.RecordingStream, rid: str, bp: rrb.Blueprint) -> None:
    """Send a blueprint whose container and view ids follow from the recording id (Rerun
    draws them at random)."""
    def fix(part, where: str) -> None:
        part.id = uuid.uuid5(uuid.UUID(rid), where)
        for i, sub in enumerate(getattr(part, "contents", None) or ()):
            if hasattr(sub, "id"):
                fix(sub, f"{where}/{i}")

    if hasattr(bp, "root_container"):
        fix(bp.root_container, "root")
    rec.send_blueprint(bp)


def _series(rec: rr.RecordingStream, rig: Rig, traj: Trajectory, log_attitude_rad: np.ndarray | None = None,
            log_rates_rad_s: np.ndarray | None = None) -> None:
    """The per-tick entities of a run (or of some of its rows): body poses, angles, rates,
    rotor speeds, torques and disturbances, one `send_columns` each."""
    times = rr.TimeColumn(TIMELINE, duration=traj.t_s)
    if traj.poses is not None:
        for j, body in enumerate(RECORDED_BODIES):
            rec.send_columns(f"rig/{body}", indexes=[times], columns=rr.Transform3D.columns(
                translation=traj.poses[:, j, :3], quaternion=wxyz_to_xyzw(traj.poses[:, j, 3:])))
    deg = traj.state * DEG_PER_RAD
    meas = traj.measured * DEG_PER_RAD
    for i, axis in enumerate(AXES):
        if axis not in rig.free:
            continue
        _scalars(rec, f"angles/{axis}_deg", times, deg[:, i])
        _scalars(rec, f"angles/{axis}_measured_deg", times, meas[:, i])
        if log_attitude_rad is None:
            _scalars(rec, f"angles/{axis}_ref_deg", times, traj.ref[:, i] * DEG_PER_RAD)
            _scalars(rec, f"torques/u_{axis}_nm", times, traj.torque_cmd_nm[:, i])
            _scalars(rec, f"disturbance/torque_{axis}_nm", times, traj.torque_dist_nm[:, i])
        else:
            _scalars(rec, f"angles/{axis}_log_deg", times, log_attitude_rad[:, i] * DEG_PER_RAD)
    for i, name_r in enumerate(_RATES):
        _scalars(rec, f"rates/{name_r}_dps", times, deg[:, 3 + i])
        _scalars(rec, f"rates/{name_r}_measured_dps", times, meas[:, 3 + i])
        if log_rates_rad_s is not None:
            _scalars(rec, f"rates/{name_r}_log_dps", times, log_rates_rad_s[:, i] * DEG_PER_RAD)
    for i in range(4):
        _scalars(rec, f"rotors/omega{i + 1}_cmd_rpm", times, traj.omega_cmd_rpm[:, i])
        _scalars(rec, f"rotors/omega{i + 1}_actual_rpm", times, traj.omega_rpm[:, i])
        if log_attitude_rad is None:
            _scalars(rec, f"disturbance/rotor{i + 1}_rpm", times, traj.rotor_dist_rpm[:, i])


def _faults(rec: rr.RecordingStream, traj: Trajectory) -> None:
    """Each fault's window (1 inside it) and, as a text, what it changed."""
    times = rr.TimeColumn(TIMELINE, duration=traj.t_s)
    for f in traj.faults:
        active = ((traj.t_s >= f.start_s) & (traj.t_s < f.end_s)).astype(float)
        _scalars(rec, f"faults/{f.name}", times, active)
        rec.log(f"fault_evidence/{f.name}", rr.TextDocument(
            f"{f.kind} [{f.start_s:g}, {f.end_s:g}) s: acted on {f.effect_ticks} of {f.window_ticks} ticks; "
            f"{f.evidence}"), static=True)


def write(path: Path | str, rig: Rig, traj: Trajectory, name: str, seed: int,
          log_attitude_rad: np.ndarray | None = None, log_rates_rad_s: np.ndarray | None = None,
          settings: dict | None = None, versions: dict | None = None) -> str:
    """Write the recording of one run atomically.

    Args:
        path: the .rrd file.
        rig: the variant that ran (its meshes are logged).
        traj: the run.
        name: the run's name (recording id with the seed).
        seed: the run's seed.
        log_attitude_rad: for replays, the logged (phi, theta, psi) (n, 3) to overlay.
        log_rates_rad_s: for replays, the logged rates (n, 3) to overlay.
        settings: the run's settings (part of the recording id).
        versions: the software versions, logged with the settings at "provenance".

    Returns:
        The recording id.
    """
    rid = recording_id(name, seed, settings)
    rec = _stream(rid)
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        _send_blueprint(rec, rid, _blueprint(rig.free, log_attitude_rad is not None, bool(traj.faults)))
        _series_styles(rec, rig.free, log_attitude_rad is not None)
        _provenance(rec, settings, versions)
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        times = rr.TimeColumn(TIMELINE, duration=traj.t_s)
        _log_meshes(rec, rig, "rig", RECORDED_BODIES)
        _series(rec, rig, traj, log_attitude_rad, log_rates_rad_s)
        _faults(rec, traj)
        if log_attitude_rad is not None and traj.poses is not None:
            _log_meshes(rec, rig, "log_rig", ("quad",), alpha=0.35)
            # ghost of the logged attitude: the rig's base frame times ZYX Euler angles
            base_id = mujoco.mj_name2id(rig.model, mujoco.mjtObj.mjOBJ_BODY, "base")
            base_q = Rotation.from_quat(wxyz_to_xyzw(rig.model.body_quat[base_id]))
            euler = Rotation.from_euler("ZYX", log_attitude_rad[:, ::-1])
            q = (base_q * euler).as_quat()
            pivot = traj.poses[:, RECORDED_BODIES.index("quad"), :3]
            rec.send_columns("log_rig/quad", indexes=[times], columns=rr.Transform3D.columns(
                translation=pivot, quaternion=q))
        rec.flush(timeout_sec=60.0)
        rec.disconnect()
    return rid


def write_comparison(path: Path | str, name: str, seed: int, rows: list, pngs: dict[str, bytes],
                     settings: dict | None = None, versions: dict | None = None) -> str:
    """A comparison's recording: the box plots as images and every run's RMSE on a
    "sample" sequence timeline, per scenario and controller.  Returns the recording id."""
    rid = recording_id(name, seed, settings)
    rec = _stream(rid)
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        views = [rrb.Spatial2DView(origin=f"plots/{s}", name=s) for s in pngs]
        series = [rrb.TimeSeriesView(origin=f"rmse/{s}", name=f"{s} RMSE [deg]") for s in pngs]
        _send_blueprint(rec, rid, rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*views), rrb.Vertical(*series))))
        _provenance(rec, settings, versions)
        for s, png in pngs.items():
            rec.log(f"plots/{s}", rr.EncodedImage(contents=png, media_type="image/png"), static=True)
        groups: dict[tuple[str, str], list] = {}
        for r in rows:
            groups.setdefault((r.scenario, r.controller), []).append(r)
        for (s, c), rs in groups.items():
            times = rr.TimeColumn("sample", sequence=[r.sample for r in rs])
            _scalars(rec, f"rmse/{s}/{c}_deg", times, [r.rmse_roll_pitch_deg for r in rs])
        rec.flush(timeout_sec=60.0)
        rec.disconnect()
    return rid


#: the compare recording's timeline: time from the start of each log's compared span [s]
#: ("log_time" is Rerun's wall clock)
COMPARE_TIMELINE = "rig_log_time"
#: the ghost of the logged attitude: light grey, translucent (RGBA, 0-255)
GHOST_RGBA = (150, 150, 150, 90)
#: the bodies a compare draws (as a run's recording does, without the stand): the gimbal's three,
#: the rotors (not spun) drawn with the quad
COMPARE_BODIES = ("yaw_ring", "pitch_ring", "quad")
#: where the 3D views look from and at [m] (world z up; the pivot is 0.6 m above the floor)
COMPARE_EYE = ((1.1, -0.9, 0.95), (0.0, 0.0, 0.6))


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (..., 4) [w x y z], broadcast."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def _qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors (..., 3) turned by unit quaternions (..., 4) [w x y z], broadcast."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def rig_poses(m: mujoco.MjModel, attitude_rad: np.ndarray, bodies=COMPARE_BODIES) -> np.ndarray:
    """World poses of bodies with the gimbal joints at the Euler angles and every other joint at 0
    (the forward kinematics of the body tree, vectorized over rows).

    Args:
        m: the compiled rig.
        attitude_rad: (phi, theta, psi) (n, 3) [rad]; an axis whose joint the model lacks
            (locked) is ignored.
        bodies: the body names.

    Returns:
        (n, len(bodies), 7): position xyz [m] and quaternion xyzw per row and body.
    """
    att = np.asarray(attitude_rad, dtype=float)
    n = len(att)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
    need: set[int] = set()
    for b in ids:
        while b > 0 and b not in need:
            need.add(b)
            b = int(m.body_parentid[b])
    quat = {0: np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))}
    pos = {0: np.zeros((n, 3))}
    for b in sorted(need):  # a parent's id is below its children's
        parent = int(m.body_parentid[b])
        q = _qmul(quat[parent], m.body_quat[b])
        x = pos[parent] + _qrot(quat[parent], m.body_pos[b]) if np.any(m.body_pos[b]) else pos[parent]
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            if name not in AXES or m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                continue  # rotors at 0
            half = 0.5 * att[:, AXES.index(name), None]
            qj = np.concatenate([np.cos(half), np.sin(half) * m.jnt_axis[j]], axis=1)
            if np.any(m.jnt_pos[j]):  # the hinge turns about its anchor
                x = x + _qrot(q, m.jnt_pos[j] - _qrot(qj, m.jnt_pos[j]))
            q = _qmul(q, qj)
        quat[b], pos[b] = q, x
    return np.stack([np.concatenate([pos[b], wxyz_to_xyzw(quat[b])], axis=1) for b in ids], axis=1)


def _drawn_meshes(m: mujoco.MjModel) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The rig's meshes merged per drawn body (COMPARE_BODIES), in that body's frame: a body not
    drawn (a rotor) joins its nearest drawn ancestor at its pose with its joints at 0.

    Returns:
        body -> (vertices (n, 3) [m], triangle indices (k, 3), vertex colours (n, 4) RGBA 0-255).
    """
    drawn = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b): b for b in COMPARE_BODIES}
    parts: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {b: [] for b in COMPARE_BODIES}
    for mesh in meshes.rig_meshes(m):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mesh.body)
        verts = mesh.vertices
        while b not in drawn and b > 0:  # up to the drawn ancestor, through each body's pose in its parent
            verts = Rotation.from_quat(wxyz_to_xyzw(m.body_quat[b])).apply(verts) + m.body_pos[b]
            b = int(m.body_parentid[b])
        if b in drawn:
            colour = np.tile((np.array(mesh.rgba) * 255).round().astype(np.uint8), (len(verts), 1))
            parts[drawn[b]].append((verts, mesh.faces, colour))
    out = {}
    for body, ps in parts.items():
        if ps:
            offsets = np.cumsum([0] + [len(v) for v, _, _ in ps[:-1]])
            out[body] = (np.concatenate([v for v, _, _ in ps]),
                         np.concatenate([f + o for (_, f, _), o in zip(ps, offsets)]),
                         np.concatenate([c for _, _, c in ps]))
    return out


def _rig_meshes(m: mujoco.MjModel, rgba: tuple[int, int, int, int] | None = None) -> dict[str, rr.Mesh3D]:
    """The drawn bodies' meshes as Rerun meshes: their own colours, or rgba for all."""
    return {body: rr.Mesh3D(vertex_positions=verts, triangle_indices=faces, vertex_colors=colours) if rgba is None
            else rr.Mesh3D(vertex_positions=verts, triangle_indices=faces, albedo_factor=np.array(rgba, np.uint8))
            for body, (verts, faces, colours) in _drawn_meshes(m).items()}


def _compare_rig(rec: rr.RecordingStream, m: mujoco.MjModel, root: str, times: rr.TimeColumn,
                 attitude_rad: np.ndarray, body_meshes: dict[str, rr.Mesh3D]) -> None:
    """The rig under root driven by an attitude: one mesh per body, static in its body; root at
    the pivot (static), each body's orientation per row (and its offset from the pivot, if it
    has one)."""
    poses = rig_poses(m, attitude_rad)
    pivot = poses[0, 0, :3]
    rec.log(root, rr.Transform3D(translation=pivot), static=True)
    for body, mesh in body_meshes.items():
        rec.log(f"{root}/{body}/mesh", mesh, static=True)
    for j, body in enumerate(COMPARE_BODIES):
        offset = poses[:, j, :3] - pivot
        columns = (rr.Transform3D.columns(quaternion=poses[:, j, 3:]) if not np.any(np.abs(offset) > 1e-12) else
                   rr.Transform3D.columns(translation=offset, quaternion=poses[:, j, 3:]))
        rec.send_columns(f"{root}/{body}", indexes=[times], columns=columns)


def _series_style(rec: rr.RecordingStream, path: str, rgb, width: float, name: str) -> None:
    rec.log(path, rr.SeriesLines(colors=[rgb], widths=width, names=name), static=True)


#: a rotor command whose mean step between rows exceeds this share of its 5-95 % span chatters [-]
CHATTER_SHARE = 0.15
#: the opacity of a chattering command's line (0-255), so that the other rotors show through it
CHATTER_ALPHA = 70


#: a chattering command is also drawn as its running mean over this long [s]
CHATTER_MEAN_S = 0.5


def _chatters(values: np.ndarray) -> bool:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) < 3:
        return False
    span = float(np.percentile(v, 95) - np.percentile(v, 5))
    return span > 0 and float(np.mean(np.abs(np.diff(v)))) > CHATTER_SHARE * span


def _rotor_rgba(rgb, values: np.ndarray) -> tuple[int, ...]:
    """A rotor's colour, faint when its command chatters (a bang-bang or saturating chain):
    drawn opaque, such a line fills its band and hides the other rotors."""
    return (*rgb, CHATTER_ALPHA) if _chatters(values) else tuple(rgb)


def _rotor_series(rec: rr.RecordingStream, path: str, times: rr.TimeColumn, t_s: np.ndarray, values: np.ndarray,
                  rgb, width: float, name: str) -> None:
    """A rotor command; when it chatters, drawn faint, with its running mean (PATH_mean) wide on
    top, so that each rotor's level stays readable beside the others."""
    _series_style(rec, path, _rotor_rgba(rgb, values), width, name)
    _scalars(rec, path, times, values)
    if _chatters(values) and len(t_s) > 2:
        n = max(1, int(round(CHATTER_MEAN_S / float(np.median(np.diff(t_s))))))
        v = np.nan_to_num(np.asarray(values, dtype=float), nan=0.0)
        csum = np.concatenate([[0.0], np.cumsum(v)])
        lo = np.maximum(np.arange(len(v)) - n + 1, 0)
        mean = (csum[np.arange(len(v)) + 1] - csum[lo]) / (np.arange(len(v)) + 1 - lo)
        _series_style(rec, f"{path}_mean", tuple(rgb), width + 1.0, f"{name} ({CHATTER_MEAN_S:g} s mean)")
        _scalars(rec, f"{path}_mean", times, mean)


def _time_axis(t_s: np.ndarray) -> rrb.TimeAxis:
    """A plot's time axis over its own log (each tab of a compare recording spans its log, not
    the longest one's)."""
    from rerun.encodings import TimeRange  # the encoding of a view range (rerun.datatypes is deprecated)

    end = float(t_s[-1]) if len(t_s) else 0.0
    return rrb.TimeAxis(view_range=TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
                                             end=rrb.TimeRangeBoundary.absolute(seconds=end)))


def _compare_log(rec: rr.RecordingStream, m: mujoco.MjModel, stem: str, tr,
                 body_meshes: tuple[dict[str, rr.Mesh3D], dict[str, rr.Mesh3D]]) -> rrb.Container:
    """One log's entities under compare/<stem> (the rig drawn with the first meshes, the ghost
    with the second), and its tab."""
    root = f"compare/{stem}"
    times = rr.TimeColumn(COMPARE_TIMELINE, duration=tr.t_s)
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # the 3D view's origin: z up
    which = tr.model
    plots: list[rrb.View] = []
    for j, axis in enumerate(AXES):
        if axis not in tr.free:
            continue
        # the log in black and wide, the model in the axis's colour on top: told apart at a glance
        log_path, model_path = f"{root}/angles/{axis}_log_deg", f"{root}/angles/{axis}_{which}_deg"
        _series_style(rec, log_path, LOG_RGB, 2.5, f"{axis} log")
        _series_style(rec, model_path, AXIS_RGB[axis], 1.5, f"{axis} {which}")
        _series_style(rec, f"{root}/error/{axis}_deg", AXIS_RGB[axis], 1.5, f"{axis} {which} - log")
        _scalars(rec, log_path, times, tr.log_rad[:, j] * DEG_PER_RAD)
        _scalars(rec, model_path, times, tr.model_rad[:, j] * DEG_PER_RAD)
        _scalars(rec, f"{root}/error/{axis}_deg", times, tr.error_rad[:, j] * DEG_PER_RAD)
        score = (f": fit {tr.fit_percent[axis]:.1f} %, RMSE {tr.rmse_deg[axis]:.2f} deg"
                 if axis in tr.fit_percent and axis in tr.rmse_deg else "")
        plots.append(rrb.TimeSeriesView(origin=f"{root}/angles", contents=[log_path, model_path],
                                        name=f"{axis} [deg]: log (black), {which} (colour){score}",
                                        axis_x=_time_axis(tr.t_s), plot_legend=rrb.PlotLegend(visible=False)))
    for i in range(4):
        if tr.model_rotor_rpm is None:  # open loop: the log's commands drive the model too
            if tr.log_rotor_rpm is not None:
                _rotor_series(rec, f"{root}/rotors/omega{i + 1}_cmd_rpm", times, tr.t_s, tr.log_rotor_rpm[:, i],
                              ROTOR_RGB[i], 1.5, f"rotor {i + 1}")
            continue
        _rotor_series(rec, f"{root}/rotors/omega{i + 1}_{which}_rpm", times, tr.t_s, tr.model_rotor_rpm[:, i],
                      ROTOR_RGB[i], 1.5, f"rotor {i + 1} {which}")
        if tr.log_rotor_rpm is not None:  # thin: a log is noisy
            _rotor_series(rec, f"{root}/rotors/omega{i + 1}_log_rpm", times, tr.t_s, tr.log_rotor_rpm[:, i],
                          LOG_ROTOR_RGB[i], 1.0, f"rotor {i + 1} log")
    colours = ", ".join(f"{i + 1} {c}" for i, c in enumerate(ROTOR_COLOUR))
    rotors = ("the log's, replayed" if tr.model_rotor_rpm is None else
              f"{which} (colour)" + (", log (grey)" if tr.log_rotor_rpm is not None else ", none in the log"))
    quiet = rrb.PlotLegend(visible=False)  # the titles name the lines: no legend over the data
    axes = ", ".join(f"{a} {AXIS_COLOUR[a]}" for a in AXES if a in tr.free)
    plots.append(rrb.TimeSeriesView(origin=f"{root}/error", name=f"{which} - log [deg]: {axes}",
                                    axis_x=_time_axis(tr.t_s), plot_legend=quiet))
    plots.append(rrb.TimeSeriesView(origin=f"{root}/rotors", name=f"rotor commands [rpm]: {colours}; {rotors}; "
                                    f"chattering: faint, with a {CHATTER_MEAN_S:g} s mean", axis_x=_time_axis(tr.t_s),
                                    plot_legend=quiet))
    _compare_rig(rec, m, f"{root}/rig", times, tr.model_rad, body_meshes[0])
    _compare_rig(rec, m, f"{root}/log_rig", times, tr.log_rad, body_meshes[1])
    status = f", {tr.status}" if tr.status else ""
    rec.log(f"{root}/about", rr.TextDocument(
        f"{tr.source}\n{tr.kind}{status}; time from {tr.start_s:g} s of the log; free: {', '.join(tr.free)}"),
        static=True)
    eye, target = COMPARE_EYE
    view3d = rrb.Spatial3DView(origin=root, contents=["$origin/rig/**", "$origin/log_rig/**"],
                               name=f"{which} (colour) and log (grey ghost)",
                               eye_controls=rrb.EyeControls3D(position=eye, look_target=target, eye_up=(0, 0, 1)))
    return rrb.Horizontal(view3d, rrb.Vertical(*plots), column_shares=[2, 3], name=tr.label)


def write_compare(path: Path | str, name: str, traces, settings: dict | None = None,
                  versions: dict | None = None) -> str:
    """A compare's recording: per log (`traces.CompareTrace`) one tab with each free axis's angle
    (the log in black, the model in the axis's colour), the model-minus-log error, the rotor
    commands, and the 3D rig twice: the model's, and a grey ghost driven by the logged attitude.
    Each log's series start at 0 on the "rig_log_time" timeline.  Returns the recording id."""
    rid = recording_id(name, 0, settings)
    rec = _stream(rid)
    m = build_rig().model
    body_meshes = (_rig_meshes(m), _rig_meshes(m, GHOST_RGBA))
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        tabs = [_compare_log(rec, m, f"log{k:02d}", tr, body_meshes) for k, tr in enumerate(traces)]
        body = rrb.Tabs(*tabs, active_tab=0) if tabs else rrb.TextDocumentView(origin="provenance")
        _send_blueprint(rec, rid, rrb.Blueprint(body, rrb.TimePanel(timeline=COMPARE_TIMELINE, state="collapsed"),
                                                rrb.BlueprintPanel(state="collapsed"),
                                                rrb.SelectionPanel(state="collapsed")))
        _provenance(rec, settings, versions)
        rec.flush(timeout_sec=60.0)
        rec.disconnect()
    return rid


def _run_series(rec: rr.RecordingStream, root: str, rig: Rig, traj: Trajectory, times: rr.TimeColumn) -> None:
    """A closed-loop run's angles, references, rates, rotor speeds and torques under `root`."""
    deg = traj.state * DEG_PER_RAD
    for i, axis in enumerate(AXES):
        if axis not in rig.free:
            continue
        _scalars(rec, f"{root}/angles/{axis}_deg", times, deg[:, i])
        _scalars(rec, f"{root}/angles/{axis}_ref_deg", times, traj.ref[:, i] * DEG_PER_RAD)
        _scalars(rec, f"{root}/torques/u_{axis}_nm", times, traj.torque_cmd_nm[:, i])
    for i, name_r in enumerate(_RATES):
        _scalars(rec, f"{root}/rates/{name_r}_dps", times, deg[:, 3 + i])
    for i in range(4):
        _scalars(rec, f"{root}/rotors/omega{i + 1}_cmd_rpm", times, traj.omega_cmd_rpm[:, i])


def write_tune(path: Path | str, name: str, seed: int, outcome, best_runs, settings: dict | None = None,
               versions: dict | None = None) -> str:
    """A tuning's recording: the cost of every evaluated candidate and the best so far on an
    "evaluation" timeline, the best cost per "iteration", and the winner's MuJoCo run of each
    scenario on "sim_time".  Returns the recording id.

    Args:
        path: the .rrd file.
        name: the tuning's name (recording id with the seed).
        seed: the search's seed.
        outcome: `identification.tune.TuneOutcome`.
        best_runs: the winner's `RunResult` per scenario (may be empty: refused winner).
        settings: the task and search settings (part of the recording id, logged at "provenance").
        versions: the software versions (logged at "provenance").
    """
    rid = recording_id(name, seed, settings)
    rec = _stream(rid)
    costs = np.concatenate(outcome.ant_costs) if outcome.ant_costs else np.zeros(0)
    finite = np.isfinite(costs)
    with np.errstate(divide="ignore"):
        log_cost = np.log10(np.where(finite & (costs > 0), costs, np.nan))
    best_so_far = np.minimum.accumulate(np.where(finite, costs, np.inf)) if len(costs) else costs
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        runs = [rrb.TimeSeriesView(origin=f"best/{r.summary.settings['scenario']}/angles",
                                   name=f"winner on {r.summary.settings['scenario']}: angles [deg]")
                for r in best_runs]
        _send_blueprint(rec, rid, rrb.Blueprint(rrb.Horizontal(
            rrb.Vertical(rrb.TimeSeriesView(origin="cost/evaluations", name="log10 cost per evaluation"),
                         rrb.TimeSeriesView(origin="cost/iterations", name="best cost per iteration")),
            rrb.Vertical(*runs) if runs else rrb.TextDocumentView(origin="best"))))
        _provenance(rec, settings, versions)
        rec.log("cost/evaluations/candidate", rr.SeriesPoints(names="candidate", marker_sizes=1.5), static=True)
        rec.log("cost/evaluations/best_so_far", rr.SeriesLines(names="best so far"), static=True)
        ev = np.flatnonzero(np.isfinite(log_cost))
        if len(ev):
            _scalars(rec, "cost/evaluations/candidate", rr.TimeColumn("evaluation", sequence=ev), log_cost[ev])
        ok = np.flatnonzero(np.isfinite(best_so_far) & (best_so_far > 0))
        if len(ok):
            _scalars(rec, "cost/evaluations/best_so_far", rr.TimeColumn("evaluation", sequence=ok),
                     np.log10(best_so_far[ok]))
        if outcome.best_cost:
            _scalars(rec, "cost/iterations/best", rr.TimeColumn("iteration", sequence=np.arange(1, len(
                outcome.best_cost) + 1)), outcome.best_cost)
        refused = int(np.sum(~finite))
        rec.log("best", rr.TextDocument(f"best cost {float(outcome.result.fun):.6g} after {int(outcome.result.nfev)} "
                                        f"evaluations ({refused} refused: unstable or infeasible); "
                                        f"{outcome.result.message}"), static=True)
        for r in best_runs:
            s = r.summary.settings["scenario"]
            _run_series(rec, f"best/{s}", r.rig, r.trajectory, rr.TimeColumn(TIMELINE, duration=r.trajectory.t_s))
        rec.flush(timeout_sec=60.0)
        rec.disconnect()
    return rid


#: the default port of each viewer URL scheme Rerun accepts
_SCHEME_PORTS = {"rerun": 443, "rerun+http": 80, "rerun+https": 443}


def viewer_address(url: str) -> tuple[str, int]:
    """The host and port of a Rerun viewer URL (rerun://, rerun+http:// or rerun+https://,
    path /proxy, as `RecordingStream.connect_grpc` takes); InputError for any other text."""
    expected = "a Rerun viewer URL like rerun+http://127.0.0.1:9876/proxy"
    parts = urllib.parse.urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        raise InputError("--connect", expected, url) from None
    if parts.scheme not in _SCHEME_PORTS or not parts.hostname or parts.path != "/proxy":
        raise InputError("--connect", expected, url)
    return parts.hostname, port or _SCHEME_PORTS[parts.scheme]


def _rows_from(traj: Trajectory, start: int) -> Trajectory:
    """The trajectory's rows from `start` on (the per-tick arrays sliced; faults kept)."""
    return dataclasses.replace(traj, **{f.name: getattr(traj, f.name)[start:] for f in dataclasses.fields(traj)
                                        if isinstance(getattr(traj, f.name), np.ndarray)})


class LiveStream:
    """A run streamed to a running Rerun viewer while it goes: the entities, paths and
    blueprint of `write`, sent in batches (one `send_columns` per entity every
    LIVE_BATCH_S of wall time, from the loop's observer), the rest at `finish`.

    The stream has a recording id of its own (a fresh one per run), so that the .rrd written
    at the end does not merge into it when opened in the same viewer.  A stream that fails
    after connecting never stops the run: `finish` says what went wrong.

    Use as a context manager (the stream is disconnected on leaving it, whatever happened):

        with LiveStream(url) as live:
            traj = simulate(..., observer=live.observe)
            problem = live.finish(rig, traj, settings, versions)

    Args:
        url: the viewer's gRPC URL (e.g. rerun+http://127.0.0.1:9876/proxy).

    Raises:
        InputError: the URL is not a viewer URL, or nothing listens there (one line, exit 2).
    """

    def __init__(self, url: str) -> None:
        host, port = viewer_address(url)
        try:
            socket.create_connection((host, port), timeout=LIVE_TIMEOUT_S).close()
        except OSError as exc:
            raise InputError("--connect", f"a running Rerun viewer at {url} (start one with `rerun`)",
                             f"none ({exc.strerror or exc})") from None
        self.url = url
        self._rid = str(uuid.uuid4())
        self._rec = _stream(self._rid)
        self._rec.connect_grpc(url)
        self._started = False
        self._sent = 0
        self._last_s = time.monotonic()
        self._error: str | None = None

    def __enter__(self) -> LiveStream:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _start(self, rig: Rig, faults: bool) -> None:
        """Blueprint, coordinates and meshes, once, before the first rows."""
        self._started = True
        _send_blueprint(self._rec, self._rid, _blueprint(rig.free, False, faults))
        _series_styles(self._rec, rig.free, False)
        self._rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_meshes(self._rec, rig, "rig", RECORDED_BODIES)

    def observe(self, rows: int, live: LiveRows) -> None:
        """The loop's observer: every LIVE_BATCH_S of wall time, send the rows not sent yet."""
        if self._error is not None or (self._started and time.monotonic() - self._last_s < LIVE_BATCH_S):
            return
        try:
            if not self._started:
                self._start(live.rig, bool(live.plan.faults))
            _series(self._rec, live.rig, live.trajectory(self._sent, rows))
        except Exception as exc:  # noqa: BLE001 - a failing live view must not stop the run
            self._error = f"{type(exc).__name__}: {exc}"
            return
        self._sent, self._last_s = rows, time.monotonic()

    def finish(self, rig: Rig, traj: Trajectory, settings: dict | None = None,
               versions: dict | None = None) -> str | None:
        """Send the rows not sent yet, the fault windows and the provenance, and wait (at most
        LIVE_TIMEOUT_S) until the viewer has them.  Returns None, or what went wrong."""
        if self._error is None:
            try:
                if not self._started:
                    self._start(rig, bool(traj.faults))
                if self._sent < len(traj.t_s):
                    _series(self._rec, rig, _rows_from(traj, self._sent))
                    self._sent = len(traj.t_s)
                _faults(self._rec, traj)
                _provenance(self._rec, settings, versions)
                self._rec.flush(timeout_sec=LIVE_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - the run's outputs are written regardless
                self._error = f"{type(exc).__name__}: {exc}"
        return self._error

    def close(self) -> None:
        """Disconnect (pending data is dropped after Rerun's own shutdown timeout)."""
        try:
            self._rec.disconnect()
        except Exception:  # noqa: BLE001 - nothing more to do for a stream that is gone
            pass
