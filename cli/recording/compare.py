"""A compare's recording (`write_compare`): one tab per log under compare/logNN/ with each free
axis's angle (the log black, the model in the axis's colour), the model-minus-log error, the
rotor commands, and the rig twice (the model's attitude, and the logged one as a grey ghost,
posed by `twin.poses`), each tab's time axis over its own log."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from quad3dof.cli.traces import (AXIS_COLOUR, AXIS_RGB, LOG_ROTOR_RGB, LOG_RGB, ROTOR_COLOUR, ROTOR_RGB,
                                 band_rgb)
from quad3dof.core.outputs import atomic_path
from quad3dof.twin import meshes, poses
from quad3dof.twin.model import AXES, build as build_rig
from quad3dof.twin.units import DEG_PER_RAD, wxyz_to_xyzw
from quad3dof.cli.recording.layout import (CHATTER_MEAN_S, provenance, recording_id, rotor_series, scalars,
    send_blueprint, series_style, stream, time_axis)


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

def rig_poses(m: mujoco.MjModel, attitude_rad: np.ndarray, bodies=COMPARE_BODIES) -> np.ndarray:
    """`twin.poses.rig_poses` of the bodies a compare draws."""
    return poses.rig_poses(m, attitude_rad, bodies)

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
        series_style(rec, log_path, LOG_RGB, 2.5, f"{axis} log")
        series_style(rec, model_path, AXIS_RGB[axis], 1.5, f"{axis} {which}")
        series_style(rec, f"{root}/error/{axis}_deg", AXIS_RGB[axis], 1.5, f"{axis} {which} - log")
        scalars(rec, log_path, times, tr.log_rad[:, j] * DEG_PER_RAD)
        scalars(rec, model_path, times, tr.model_rad[:, j] * DEG_PER_RAD)
        scalars(rec, f"{root}/error/{axis}_deg", times, tr.error_rad[:, j] * DEG_PER_RAD)
        contents = [log_path, model_path]
        if tr.band_low_rad is not None and tr.band_high_rad is not None:  # the 90 % band's edges, faint
            for edge, values in (("low", tr.band_low_rad), ("high", tr.band_high_rad)):
                path_ = f"{root}/angles/{axis}_band_{edge}_deg"
                series_style(rec, path_, band_rgb(AXIS_RGB[axis]), 1.0, f"{axis} 90 % band, {edge}")
                scalars(rec, path_, times, values[:, j] * DEG_PER_RAD)
                contents.append(path_)
        score = (f": fit {tr.fit_percent[axis]:.1f} %, RMSE {tr.rmse_deg[axis]:.2f} deg"
                 if axis in tr.fit_percent and axis in tr.rmse_deg else "")
        band = ", 90 % band (faint)" if len(contents) > 2 else ""
        plots.append(rrb.TimeSeriesView(origin=f"{root}/angles", contents=contents,
                                        name=f"{axis} [deg]: log (black), {which} (colour){band}{score}",
                                        axis_x=time_axis(tr.t_s), plot_legend=rrb.PlotLegend(visible=False)))
    for i in range(4):
        if tr.model_rotor_rpm is None:  # open loop: the log's commands drive the model too
            if tr.log_rotor_rpm is not None:
                rotor_series(rec, f"{root}/rotors/omega{i + 1}_cmd_rpm", times, tr.t_s, tr.log_rotor_rpm[:, i],
                              ROTOR_RGB[i], 1.5, f"rotor {i + 1}")
            continue
        rotor_series(rec, f"{root}/rotors/omega{i + 1}_{which}_rpm", times, tr.t_s, tr.model_rotor_rpm[:, i],
                      ROTOR_RGB[i], 1.5, f"rotor {i + 1} {which}")
        if tr.log_rotor_rpm is not None:  # thin: a log is noisy
            rotor_series(rec, f"{root}/rotors/omega{i + 1}_log_rpm", times, tr.t_s, tr.log_rotor_rpm[:, i],
                          LOG_ROTOR_RGB[i], 1.0, f"rotor {i + 1} log")
    colours = ", ".join(f"{i + 1} {c}" for i, c in enumerate(ROTOR_COLOUR))
    rotors = ("the log's, replayed" if tr.model_rotor_rpm is None else
              f"{which} (colour)" + (", log (grey)" if tr.log_rotor_rpm is not None else ", none in the log"))
    quiet = rrb.PlotLegend(visible=False)  # the titles name the lines: no legend over the data
    axes = ", ".join(f"{a} {AXIS_COLOUR[a]}" for a in AXES if a in tr.free)
    plots.append(rrb.TimeSeriesView(origin=f"{root}/error", name=f"{which} - log [deg]: {axes}",
                                    axis_x=time_axis(tr.t_s), plot_legend=quiet))
    plots.append(rrb.TimeSeriesView(origin=f"{root}/rotors", name=f"rotor commands [rpm]: {colours}; {rotors}; "
                                    f"chattering: faint, with a {CHATTER_MEAN_S:g} s mean", axis_x=time_axis(tr.t_s),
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
    rec = stream(rid)
    m = build_rig().model
    body_meshes = (_rig_meshes(m), _rig_meshes(m, GHOST_RGBA))
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        tabs = [_compare_log(rec, m, f"log{k:02d}", tr, body_meshes) for k, tr in enumerate(traces)]
        body = rrb.Tabs(*tabs, active_tab=0) if tabs else rrb.TextDocumentView(origin="provenance")
        send_blueprint(rec, rid, rrb.Blueprint(body, rrb.TimePanel(timeline=COMPARE_TIMELINE, state="collapsed"),
                                                rrb.BlueprintPanel(state="collapsed"),
                                                rrb.SelectionPanel(state="collapsed")))
        provenance(rec, settings, versions)
        rec.flush(timeout_sec=60.0)
        rec.disconnect()
    return rid
