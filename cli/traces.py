"""What `quad3dof compare` shows per log (an entry-point module: only the CLI imports it): the
log and the model on one time axis, for the recording (`recording.write_compare`) and the
PNGs (`plots.compare_png`) alike.

Open-loop logs are shown over the window the twin replayed (time from the window's start),
closed-loop logs over the re-run (time from motors-on, where it starts).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from quad3dof.core.errors import InputError
from quad3dof.twin.model import AXES

#: a log's name in a file name: these characters only (others become "_")
_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")
#: series colours (RGB, 0-255) of the recordings and the PNGs: a log in black, a model per axis
#: (roll red, pitch green, yaw blue); rotors 1 (front) to 4 (right) in four other colours, a
#: log's own rotor commands beside a model's in greys
LOG_RGB = (20, 20, 20)
AXIS_RGB = {"roll": (214, 39, 40), "pitch": (44, 160, 44), "yaw": (31, 119, 180)}
ROTOR_RGB = ((255, 127, 14), (148, 103, 189), (140, 86, 75), (23, 190, 207))
LOG_ROTOR_RGB = ((40, 40, 40), (90, 90, 90), (130, 130, 130), (170, 170, 170))
#: how far a prediction band's shade goes from its axis's colour towards white [-]
BAND_TINT = 0.75


def band_rgb(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    """An axis's colour moved BAND_TINT of the way to white: its band's shade under its lines."""
    r, g, b = (round(c + BAND_TINT * (255 - c)) for c in rgb)
    return (r, g, b)


#: the colours' names, for titles that stand in for legends
AXIS_COLOUR = {"roll": "red", "pitch": "green", "yaw": "blue"}
ROTOR_COLOUR = ("orange", "purple", "brown", "cyan")


@dataclasses.dataclass(frozen=True)
class CompareTrace:
    """One log against the model.

    Attributes:
        name: a file-safe name, unique among the compared logs (the PNG's stem).
        title: the log's file (as the manifest names it).
        source: the log's source (file and manifest).
        kind: "open loop" (the log's rotor commands replayed) or "closed loop" (the rig's
            controller chain re-run on the twin).
        model: the model's name in the series ("twin").
        free: the free axes of the log.
        t_s: time from the span's start (n,) [s].
        start_s: the span's start in the log's own time [s].
        log_rad: the logged (phi, theta, psi) (n, 3) [rad]; locked axes 0.
        model_rad: the model's (phi, theta, psi) (n, 3) [rad]; locked axes 0.
        log_rotor_rpm: the logged rotor commands (n, 4) [rpm], or None (the log has none).
        model_rotor_rpm: the twin's own rotor commands (n, 4) [rpm] (closed loop), or None
            (open loop: the model replays the log's).
        motors_on_s: when the rotors start, on t_s [s], or None (before the span).
        fit_percent: the score's NRMSE fit per free axis [%].
        rmse_deg: the score's RMSE per free axis [deg].
        status: "" (open loop), "completed" or "diverged: ..." (closed loop).
        band_low_rad, band_high_rad: the model's 90 % prediction band (n, 3) [rad] (NaN where it has
            none), or None (no posterior in the rig file, or not asked for).
    """

    name: str
    title: str
    source: str
    kind: str
    model: str
    free: tuple[str, ...]
    t_s: np.ndarray
    start_s: float
    log_rad: np.ndarray
    model_rad: np.ndarray
    log_rotor_rpm: np.ndarray | None
    model_rotor_rpm: np.ndarray | None
    motors_on_s: float | None
    fit_percent: dict[str, float]
    rmse_deg: dict[str, float]
    status: str = ""
    band_low_rad: np.ndarray | None = None
    band_high_rad: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.t_s)
        if n < 1:
            raise InputError(f"{self.source}: rows", "one or more rows to show", n)
        for field, value, cols in (("log_rad", self.log_rad, 3), ("model_rad", self.model_rad, 3),
                                   ("log_rotor_rpm", self.log_rotor_rpm, 4),
                                   ("model_rotor_rpm", self.model_rotor_rpm, 4),
                                   ("band_low_rad", self.band_low_rad, 3), ("band_high_rad", self.band_high_rad, 3)):
            if value is not None and np.shape(value) != (n, cols):
                raise InputError(f"{self.source}: {field}", f"shape ({n}, {cols})", np.shape(value))
        if self.kind not in ("open loop", "closed loop"):
            raise InputError("kind", "open loop or closed loop", self.kind)

    @property
    def label(self) -> str:
        """The log's file and its folder, without the suffix (a tab's name)."""
        return "/".join(Path(self.title.replace("\\", "/")).with_suffix("").parts[-2:])

    @property
    def error_rad(self) -> np.ndarray:
        """Model minus log (n, 3) [rad]."""
        return self.model_rad - self.log_rad


def _title(source: str) -> str:
    return source.split(": ")[-1]


def _stem(source: str) -> str:
    """A manifest log's path below the rig-data folder, or a plain file's name, file-safe."""
    if ": " not in source:
        return _SAFE.sub("_", Path(source).stem).strip("_") or "log"
    parts = [p for p in _title(source).replace("\\", "/").split("/") if p not in ("", ".", "..")]
    if parts and parts[0] == "data":  # the rig-data folder every manifest path starts with
        parts = parts[1:]
    parts[-1] = Path(parts[-1]).stem if parts else "log"
    return _SAFE.sub("_", "_".join(parts)).strip("_") or "log"


def _unique(stems: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for s in stems:
        seen[s] = seen.get(s, 0) + 1
        out.append(s if seen[s] == 1 else f"{s}_{seen[s]}")
    return out


def _locked_zero(attitude: np.ndarray, free: tuple[str, ...]) -> np.ndarray:
    out = np.array(attitude[:, :3], dtype=float)
    for j, axis in enumerate(AXES):
        if axis not in free:
            out[:, j] = 0.0
    return out


def _band(bands: Sequence, k: int, n: int, free: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The k-th band's first n rows as a trace's band fields (locked axes NaN), or none."""
    if k >= len(bands):
        return {}
    lo, hi = (np.array(b[:n, :3], dtype=float) for b in bands[k])
    for j, axis in enumerate(AXES):
        if axis not in free:
            lo[:, j] = hi[:, j] = np.nan
    return {"band_low_rad": lo, "band_high_rad": hi}


def traces(windows: Sequence, preds: Sequence, open_scores: Sequence = (), runs: Sequence = (),
           closed_scores: Sequence = (), open_bands: Sequence = (), closed_bands: Sequence = ()) -> list[CompareTrace]:
    """Every compared log as a trace: the open-loop replays first, then the closed-loop re-runs.

    Args:
        windows: the open-loop windows replayed (`identification.windows.Window`).
        preds: the twin's angles over each window (rows, >= 3 columns) [rad].
        open_scores: the replays' `LogScore`s, in the order of windows.
        runs: the closed-loop re-runs (`identification.compare.ClosedLoopRun`), from motors-on.
        closed_scores: their `ClosedLoopScore`s, in the order of runs.
        open_bands, closed_bands: the 90 % bands (low, high), each (rows, 3) [rad], of the windows and of
            the re-runs (from motors-on), in their order (empty: none).
    """
    rows = []
    for k, (w, pr) in enumerate(zip(windows, preds)):
        lg, a, b = w.log, w.start, w.stop
        sc = open_scores[k] if k < len(open_scores) else None
        t = lg.t_s[a:b]
        rows.append(dict(title=_title(lg.source), source=lg.source, kind="open loop", model="twin", free=lg.free,
                         t_s=t - t[0], start_s=float(t[0]), log_rad=_locked_zero(lg.attitude[a:b], lg.free),
                         model_rad=_locked_zero(np.asarray(pr), lg.free),
                         log_rotor_rpm=None if lg.omega_rpm is None else lg.omega_rpm[a:b],
                         model_rotor_rpm=None,
                         motors_on_s=lg.motors_on_s - t[0] if lg.motors_on_s > t[0] else None,
                         fit_percent=dict(sc.fit_percent) if sc else {}, rmse_deg=dict(sc.rmse_deg) if sc else {},
                         **_band(open_bands, k, len(t), lg.free)))
    for k, run in enumerate(runs):
        lg, traj, a = run.log, run.trajectory, run.first_row
        n = min(len(traj.t_s), len(lg.t_s) - a)
        if n == 0:  # diverged on its first tick: its score says so, there is nothing to draw
            continue
        sc = closed_scores[k] if k < len(closed_scores) else None
        t = lg.t_s[a:a + n]
        rows.append(dict(title=_title(lg.source), source=lg.source, kind="closed loop", model="twin", free=lg.free,
                         t_s=t - t[0], start_s=float(t[0]), log_rad=_locked_zero(lg.attitude[a:a + n], lg.free),
                         model_rad=_locked_zero(traj.state[:n], lg.free),
                         log_rotor_rpm=None if lg.omega_rpm is None else lg.omega_rpm[a:a + n],
                         model_rotor_rpm=np.asarray(traj.omega_cmd_rpm[:n], dtype=float),
                         motors_on_s=0.0, fit_percent=dict(sc.score.fit_percent) if sc else {},
                         rmse_deg=dict(sc.score.rmse_deg) if sc else {}, status=sc.status if sc else "",
                         **_band(closed_bands, k, n, lg.free)))
    names = _unique([_stem(r["source"]) for r in rows])
    return [CompareTrace(name=nm, **r) for nm, r in zip(names, rows)]
