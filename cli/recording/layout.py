"""A recording's layout and look: the views (blueprints with ids derived from the recording id),
the line styles (one colour per axis and rotor; what a line is by its weight and shade), the
stream and its provenance; shared by the run, compare and live recordings."""

from __future__ import annotations

import json
import uuid

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

from quad3dof.cli.traces import AXIS_COLOUR, AXIS_RGB, LOG_RGB, ROTOR_COLOUR, ROTOR_RGB
from quad3dof.twin.model import AXES


TIMELINE = "sim_time"

RATES = ("p", "q", "r")

def mix(rgb, toward: int, share: float) -> tuple[int, int, int]:
    """rgb moved `share` of the way to grey level `toward` (255 white, 0 black)."""
    red, green, blue = (int(round(c + (toward - c) * share)) for c in rgb)
    return red, green, blue

def series_style(rec: rr.RecordingStream, path: str, rgb, width: float, name: str) -> None:
    rec.log(path, rr.SeriesLines(colors=[rgb], widths=width, names=name), static=True)

def series_styles(rec: rr.RecordingStream, free: tuple[str, ...], replay: bool) -> None:
    """One colour per axis (and per rotor); what a line is by its weight and shade: the twin
    wide in the axis's colour, the AHRS reading light and thin, the reference dark, a log black."""
    for i, axis in enumerate(AXES):
        rgb = AXIS_RGB[axis]
        if axis in free:
            series_style(rec, f"angles/{axis}_deg", rgb, 2.5, f"{axis} twin")
            series_style(rec, f"angles/{axis}_measured_deg", mix(rgb, 255, 0.55), 1.0, f"{axis} AHRS")
            if replay:
                series_style(rec, f"angles/{axis}_log_deg", LOG_RGB, 1.5, f"{axis} log")
            else:
                series_style(rec, f"angles/{axis}_ref_deg", mix(rgb, 0, 0.5), 1.5, f"{axis} reference")
                series_style(rec, f"torques/u_{axis}_nm", rgb, 1.5, f"{axis} torque")
                series_style(rec, f"disturbance/torque_{axis}_nm", rgb, 1.5, f"{axis} torque")
        rate = RATES[i]
        series_style(rec, f"rates/{rate}_dps", rgb, 2.0, f"{rate} ({axis}) twin")
        series_style(rec, f"rates/{rate}_measured_dps", mix(rgb, 255, 0.55), 1.0, f"{rate} ({axis}) AHRS")
        if replay:
            series_style(rec, f"rates/{rate}_log_dps", LOG_RGB, 1.0, f"{rate} log")
    for i, rgb in enumerate(ROTOR_RGB):
        series_style(rec, f"rotors/omega{i + 1}_actual_rpm", rgb, 2.0, f"rotor {i + 1} speed")
        series_style(rec, f"rotors/omega{i + 1}_cmd_rpm", (*rgb, 120), 1.0, f"rotor {i + 1} command")
        if not replay:
            series_style(rec, f"disturbance/rotor{i + 1}_rpm", rgb, 1.5, f"rotor {i + 1} [rpm]")

def blueprint(free: tuple[str, ...], replay: bool, faults: bool = False) -> rrb.Blueprint:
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

def scalars(rec: rr.RecordingStream, path: str, times: rr.TimeColumn, values: npt.ArrayLike) -> None:
    rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))

def recording_id(name: str, seed: int, settings: dict | None = None) -> str:
    """A deterministic recording id for a run: same name, seed and settings, same id; any
    difference in the settings (controller, variant, duration, perturbation, ...) another id."""
    key = f"quad3dof/{name}/{seed}"
    if settings is not None:
        key += "/" + json.dumps(settings, sort_keys=True, default=str)
    return str(uuid.uuid5(uuid.NAMESPACE_URL, key))

def stream(rid: str) -> rr.RecordingStream:
    """A recording stream with the given id and no wall-clock timeline."""
    rec = rr.RecordingStream("quad3dof", recording_id=rid, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec

def provenance(rec: rr.RecordingStream, settings: dict | None, versions: dict | None) -> None:
    """The settings (with the seed) and the software versions that made the recording, as a
    static JSON text at "provenance"."""
    if settings is not None or versions is not None:
        text = json.dumps({"settings": settings, "versions": versions}, indent=2, sort_keys=True, default=str)
        rec.log("provenance", rr.TextDocument(text), static=True)

def send_blueprint(rec: rr.RecordingStream, rid: str, bp: rrb.Blueprint) -> None:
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

#: a rotor command whose mean step between rows exceeds this share of its 5-95 % span chatters [-]
CHATTER_SHARE = 0.15

#: the opacity of a chattering command's line (0-255), so that the other rotors show through it
CHATTER_ALPHA = 70

#: a chattering command is also drawn as its running mean over this long [s]
CHATTER_MEAN_S = 0.5

def chatters(values: np.ndarray) -> bool:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) < 3:
        return False
    span = float(np.percentile(v, 95) - np.percentile(v, 5))
    return span > 0 and float(np.mean(np.abs(np.diff(v)))) > CHATTER_SHARE * span

def rotor_rgba(rgb, values: np.ndarray) -> tuple[int, ...]:
    """A rotor's colour, faint when its command chatters (a bang-bang or saturating chain):
    drawn opaque, such a line fills its band and hides the other rotors."""
    return (*rgb, CHATTER_ALPHA) if chatters(values) else tuple(rgb)

def rotor_series(rec: rr.RecordingStream, path: str, times: rr.TimeColumn, t_s: np.ndarray, values: np.ndarray,
                  rgb, width: float, name: str) -> None:
    """A rotor command; when it chatters, drawn faint, with its running mean (PATH_mean) wide on
    top, so that each rotor's level stays readable beside the others."""
    series_style(rec, path, rotor_rgba(rgb, values), width, name)
    scalars(rec, path, times, values)
    if chatters(values) and len(t_s) > 2:
        n = max(1, int(round(CHATTER_MEAN_S / float(np.median(np.diff(t_s))))))
        v = np.asarray(values, dtype=float)
        ok = np.isfinite(v)
        csum = np.concatenate([[0.0], np.cumsum(np.where(ok, v, 0.0))])  # a gap adds nothing ...
        cnum = np.concatenate([[0], np.cumsum(ok)])  # ... and is not counted
        k = np.arange(len(v))
        lo = np.maximum(k - n + 1, 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = (csum[k + 1] - csum[lo]) / (cnum[k + 1] - cnum[lo])  # NaN where the window holds no sample
        series_style(rec, f"{path}_mean", tuple(rgb), width + 1.0, f"{name} ({CHATTER_MEAN_S:g} s mean)")
        scalars(rec, f"{path}_mean", times, mean)

def time_axis(t_s: np.ndarray) -> rrb.TimeAxis:
    """A plot's time axis over its own log (each tab of a compare recording spans its log, not
    the longest one's)."""
    from rerun.encodings import TimeRange  # the encoding of a view range (rerun.datatypes is deprecated)

    end = float(t_s[-1]) if len(t_s) else 0.0
    return rrb.TimeAxis(view_range=TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
                                             end=rrb.TimeRangeBoundary.absolute(seconds=end)))
