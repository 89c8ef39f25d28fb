"""The recordings of runs (`write`), comparisons (`write_comparison`) and tunes (`write_tune`):
the run is simulated first, then whole series are sent with `send_columns` on the sim-time
timeline, and the file is written atomically."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from quad3dof.core.outputs import atomic_path
from quad3dof.twin import meshes
from quad3dof.twin.loop import RECORDED_BODIES, Trajectory
from quad3dof.twin.model import AXES, Rig
from quad3dof.twin.units import DEG_PER_RAD, wxyz_to_xyzw
from quad3dof.cli.recording.layout import (blueprint, provenance, RATES, recording_id, scalars, send_blueprint,
    series_styles, stream, TIMELINE)


def log_meshes(rec: rr.RecordingStream, rig: Rig, root: str, bodies, alpha: float | None = None) -> None:
    for m in meshes.rig_meshes(rig.model):
        if m.body not in bodies:
            continue
        rgba = np.array(m.rgba)
        if alpha is not None:
            rgba[3] = alpha
        rec.log(f"{root}/{m.body}/{m.name}",
                rr.Mesh3D(vertex_positions=m.vertices, triangle_indices=m.faces,
                          albedo_factor=(rgba * 255).astype(np.uint8)), static=True)

def series(rec: rr.RecordingStream, rig: Rig, traj: Trajectory, log_attitude_rad: np.ndarray | None = None,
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
        scalars(rec, f"angles/{axis}_deg", times, deg[:, i])
        scalars(rec, f"angles/{axis}_measured_deg", times, meas[:, i])
        if log_attitude_rad is None:
            scalars(rec, f"angles/{axis}_ref_deg", times, traj.ref[:, i] * DEG_PER_RAD)
            scalars(rec, f"torques/u_{axis}_nm", times, traj.torque_cmd_nm[:, i])
            scalars(rec, f"disturbance/torque_{axis}_nm", times, traj.torque_dist_nm[:, i])
        else:
            scalars(rec, f"angles/{axis}_log_deg", times, log_attitude_rad[:, i] * DEG_PER_RAD)
    for i, name_r in enumerate(RATES):
        scalars(rec, f"rates/{name_r}_dps", times, deg[:, 3 + i])
        scalars(rec, f"rates/{name_r}_measured_dps", times, meas[:, 3 + i])
        if log_rates_rad_s is not None:
            scalars(rec, f"rates/{name_r}_log_dps", times, log_rates_rad_s[:, i] * DEG_PER_RAD)
    for i in range(4):
        scalars(rec, f"rotors/omega{i + 1}_cmd_rpm", times, traj.omega_cmd_rpm[:, i])
        scalars(rec, f"rotors/omega{i + 1}_actual_rpm", times, traj.omega_rpm[:, i])
        if log_attitude_rad is None:
            scalars(rec, f"disturbance/rotor{i + 1}_rpm", times, traj.rotor_dist_rpm[:, i])

def log_faults(rec: rr.RecordingStream, traj: Trajectory) -> None:
    """Each fault's window (1 inside it) and, as a text, what it changed."""
    times = rr.TimeColumn(TIMELINE, duration=traj.t_s)
    for f in traj.faults:
        active = ((traj.t_s >= f.start_s) & (traj.t_s < f.end_s)).astype(float)
        scalars(rec, f"faults/{f.name}", times, active)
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
    rec = stream(rid)
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        send_blueprint(rec, rid, blueprint(rig.free, log_attitude_rad is not None, bool(traj.faults)))
        series_styles(rec, rig.free, log_attitude_rad is not None)
        provenance(rec, settings, versions)
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        times = rr.TimeColumn(TIMELINE, duration=traj.t_s)
        log_meshes(rec, rig, "rig", RECORDED_BODIES)
        series(rec, rig, traj, log_attitude_rad, log_rates_rad_s)
        log_faults(rec, traj)
        if log_attitude_rad is not None and traj.poses is not None:
            log_meshes(rec, rig, "log_rig", ("quad",), alpha=0.35)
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
    rec = stream(rid)
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        views = [rrb.Spatial2DView(origin=f"plots/{s}", name=s) for s in pngs]
        series = [rrb.TimeSeriesView(origin=f"rmse/{s}", name=f"{s} RMSE [deg]") for s in pngs]
        send_blueprint(rec, rid, rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*views), rrb.Vertical(*series))))
        provenance(rec, settings, versions)
        for s, png in pngs.items():
            rec.log(f"plots/{s}", rr.EncodedImage(contents=png, media_type="image/png"), static=True)
        groups: dict[tuple[str, str], list] = {}
        for r in rows:
            groups.setdefault((r.scenario, r.controller), []).append(r)
        for (s, c), rs in groups.items():
            times = rr.TimeColumn("sample", sequence=[r.sample for r in rs])
            scalars(rec, f"rmse/{s}/{c}_deg", times, [r.rmse_roll_pitch_deg for r in rs])
        rec.flush(timeout_sec=60.0)
        rec.disconnect()
    return rid

def _run_series(rec: rr.RecordingStream, root: str, rig: Rig, traj: Trajectory, times: rr.TimeColumn) -> None:
    """A closed-loop run's angles, references, rates, rotor speeds and torques under `root`."""
    deg = traj.state * DEG_PER_RAD
    for i, axis in enumerate(AXES):
        if axis not in rig.free:
            continue
        scalars(rec, f"{root}/angles/{axis}_deg", times, deg[:, i])
        scalars(rec, f"{root}/angles/{axis}_ref_deg", times, traj.ref[:, i] * DEG_PER_RAD)
        scalars(rec, f"{root}/torques/u_{axis}_nm", times, traj.torque_cmd_nm[:, i])
    for i, name_r in enumerate(RATES):
        scalars(rec, f"{root}/rates/{name_r}_dps", times, deg[:, 3 + i])
    for i in range(4):
        scalars(rec, f"{root}/rotors/omega{i + 1}_cmd_rpm", times, traj.omega_cmd_rpm[:, i])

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
    rec = stream(rid)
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
        send_blueprint(rec, rid, rrb.Blueprint(rrb.Horizontal(
            rrb.Vertical(rrb.TimeSeriesView(origin="cost/evaluations", name="log10 cost per evaluation"),
                         rrb.TimeSeriesView(origin="cost/iterations", name="best cost per iteration")),
            rrb.Vertical(*runs) if runs else rrb.TextDocumentView(origin="best"))))
        provenance(rec, settings, versions)
        rec.log("cost/evaluations/candidate", rr.SeriesPoints(names="candidate", marker_sizes=1.5), static=True)
        rec.log("cost/evaluations/best_so_far", rr.SeriesLines(names="best so far"), static=True)
        ev = np.flatnonzero(np.isfinite(log_cost))
        if len(ev):
            scalars(rec, "cost/evaluations/candidate", rr.TimeColumn("evaluation", sequence=ev), log_cost[ev])
        ok = np.flatnonzero(np.isfinite(best_so_far) & (best_so_far > 0))
        if len(ok):
            scalars(rec, "cost/evaluations/best_so_far", rr.TimeColumn("evaluation", sequence=ok),
                     np.log10(best_so_far[ok]))
        if outcome.best_cost:
            scalars(rec, "cost/iterations/best", rr.TimeColumn("iteration", sequence=np.arange(1, len(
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
