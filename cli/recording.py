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

from quad3dof.twin import meshes
from quad3dof.twin.errors import InputError
from quad3dof.twin.loop import RECORDED_BODIES, LiveRows, Trajectory
from quad3dof.twin.model import AXES, Rig
from quad3dof.twin.outputs import atomic_path
from quad3dof.twin.units import DEG_PER_RAD, wxyz_to_xyzw

TIMELINE = "sim_time"
#: series colours: a log in black, a model per axis (roll red, pitch green, yaw blue)
LOG_RGB = (20, 20, 20)
AXIS_RGB = {"roll": (214, 39, 40), "pitch": (44, 160, 44), "yaw": (31, 119, 180)}
_RATES = ("p", "q", "r")
#: wall time between two live batches [s]
LIVE_BATCH_S = 0.25
#: how long connecting to a viewer, and flushing to it at the end, may take [s]
LIVE_TIMEOUT_S = 5.0


def _blueprint(replay: bool, faults: bool = False) -> rrb.Blueprint:
    series = [rrb.TimeSeriesView(origin="angles", name="Euler angles [deg]"),
              rrb.TimeSeriesView(origin="rates", name="rates [deg/s]"),
              rrb.TimeSeriesView(origin="rotors", name="rotor speeds [rpm]")]
    if not replay:
        series.append(rrb.TimeSeriesView(origin="torques", name="control torques [N m]"))
        series.append(rrb.TimeSeriesView(origin="disturbance", name="disturbances [N m, rpm]"))
    if faults:
        series.append(rrb.TimeSeriesView(origin="faults", name="faults (1 = window open)"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Spatial3DView(origin="/", contents=["rig/**", "log_rig/**"], name="rig"),
                                        rrb.Vertical(*series), column_shares=[2, 3]),
                         collapse_panels=True)


def _scalars(rec: rr.RecordingStream, path: str, times: rr.TimeColumn, values: npt.ArrayLike) -> None:
    rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def _log_meshes(rec: rr.RecordingStream, rig: Rig, root: str, bodies, alpha: float | None = None) -> None:
    for m in meshes.model_meshes(rig.model):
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
        _send_blueprint(rec, rid, _blueprint(log_attitude_rad is not None, bool(traj.faults)))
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


def write_compare(path: Path | str, name: str, logs, preds, which: str, settings: dict | None = None,
                  versions: dict | None = None) -> str:
    """Log and model angles overlaid, one group per log, on a per-log time axis [s] (the
    "rig_log_time" timeline: "log_time" is Rerun's wall clock).  Returns the recording id."""
    rid = recording_id(name, 0, settings)
    rec = _stream(rid)
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        views = []
        for k, (lg, pr) in enumerate(zip(logs, preds)):
            a, b = lg.window
            stem = f"log{k:02d}"
            times = rr.TimeColumn("rig_log_time", duration=lg.t_s[a:b])
            for j, axis in enumerate(AXES):
                if axis in lg.free:
                    # the log in black, the model in the axis's colour, the error in the same colour
                    # (light): told apart at a glance
                    rec.log(f"compare/{stem}/angles/{axis}_log_deg",
                            rr.SeriesLines(colors=[LOG_RGB], widths=2.5, names=f"{axis} log"), static=True)
                    rec.log(f"compare/{stem}/angles/{axis}_{which}_deg",
                            rr.SeriesLines(colors=[AXIS_RGB[axis]], widths=1.5, names=f"{axis} {which}"), static=True)
                    rec.log(f"compare/{stem}/error/{axis}_deg",
                            rr.SeriesLines(colors=[AXIS_RGB[axis]], names=f"{axis} {which} - log"), static=True)
                    _scalars(rec, f"compare/{stem}/angles/{axis}_log_deg", times, lg.attitude[a:b, j] * DEG_PER_RAD)
                    _scalars(rec, f"compare/{stem}/angles/{axis}_{which}_deg", times, pr[:, j] * DEG_PER_RAD)
                    _scalars(rec, f"compare/{stem}/error/{axis}_deg", times,
                             (pr[:, j] - lg.attitude[a:b, j]) * DEG_PER_RAD)
            if lg.omega_rpm is not None:
                for i in range(4):
                    _scalars(rec, f"compare/{stem}/rotors/omega{i + 1}_cmd_rpm", times, lg.omega_rpm[a:b, i])
            rec.log(f"compare/{stem}", rr.TextDocument(lg.source), static=True)
            title = lg.source.split("/")[-1]
            views.append(rrb.Vertical(
                rrb.TimeSeriesView(origin=f"compare/{stem}/angles", name=f"{title}: angles [deg]"),
                rrb.TimeSeriesView(origin=f"compare/{stem}/error", name=f"{title}: {which} - log [deg]"),
                rrb.TimeSeriesView(origin=f"compare/{stem}/rotors", name=f"{title}: rotor commands [rpm]"),
                row_shares=[3, 2, 2]))
        _send_blueprint(rec, rid, rrb.Blueprint(rrb.Grid(*views)))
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
        _send_blueprint(self._rec, self._rid, _blueprint(False, faults))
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
