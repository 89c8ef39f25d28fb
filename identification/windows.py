"""The one window rule: which rows of a log the twin replays, for fitting and scoring alike.

After shared/rig-data/reference-fit.md.  A window starts at motion onset: the last quiescent
row (every free Euler rate's centred 3-row mean below QUIET_DPS) before the first excursion of
more than EXCURSION_DEG from the attitude at motors-on (the first row when the log moves at
once).  It ends one row before the first of: a free roll or pitch angle within STOP_MARGIN_DEG
of a stop (a stop the axis starts in is disarmed until the angle has left it by REARM_DEG), an
impact (a free rate changes by more than IMPACT_DPS within two rows, or reverses sign from
above REVERSAL_DPS; the window ends three rows earlier), the log's end, or MAX_WINDOW_S.

The reference's rule also ends a window at a stall or at a collapse of the dominant rate; those
end a replayable stretch wherever the excitation reverses on purpose (a doublet), so they are
not part of this rule (on the shared runs they never end a window within the fit's horizon).

The fit replays the first FIT_SPAN_S of each window cut into segments of HORIZON_S, each from
its measured start (`segments`: the reference found 1 s windows generalise better than whole
ones); scores replay whole windows from their start.  Moving a start by one row moves a short
window's score by up to 16 points, so the rule is fixed here and used everywhere.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from quad3dof.core.errors import InputError
from quad3dof.twin import kinematics
from quad3dof.twin.logio import Log
from quad3dof.twin.variants import AXES

QUIET_DPS = 3.0
EXCURSION_DEG = 4.0
STOPS_DEG = {"roll": (-33.0, 40.0), "pitch": (-53.0, 43.0)}  # rig-data README, motors off
STOP_MARGIN_DEG = 2.0
REARM_DEG = 3.0
IMPACT_DPS = 60.0
REVERSAL_DPS = 30.0
MAX_WINDOW_S = 5.0
#: the fit's replay horizon: segments of a window at most this long [s]
HORIZON_S = 1.0
#: the fit replays this much of each window, from its start [s]
FIT_SPAN_S = 2.0
MIN_ROWS = 5
#: weight floor of a (window, axis): residuals are divided by sqrt(n) max(std(y), this) [deg]
WEIGHT_FLOOR_DEG = 5.0


@dataclasses.dataclass(frozen=True)
class Window:
    """A stretch of an open-loop log the twin replays from its first row.

    Attributes:
        log: the log.
        start: first row (the replay's initial state).
        stop: one past the last row.
        ended_by: what ended it ("stop roll", "impact pitch", "the end", "5 s", "segment", ...).
        family: the experiment family (pitch, roll, yaw, roll-pitch, 3dof, other).
        start_offset: added to the measured start state on the free axes: (roll, pitch, yaw angle
            [rad], their Euler rates [rad/s]) (6,); () for none (the fit's start-state estimate,
            `fit.StartStates`).
    """

    log: Log
    start: int
    stop: int
    ended_by: str
    family: str
    start_offset: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.start_offset and (len(self.start_offset) != 6
                                  or not all(np.isfinite(v) for v in self.start_offset)):
            raise InputError("start_offset", "6 finite offsets (3 angles [rad], 3 rates [rad/s]) or none",
                             self.start_offset)

    @property
    def rows(self) -> int:
        return self.stop - self.start

    @property
    def free_mask(self) -> np.ndarray:
        """(3,) True on the free axes."""
        return np.array([a in self.log.free for a in AXES])

    @property
    def attitude0(self) -> np.ndarray:
        """The angles at the start (3,) [rad]: the measured ones (plus `start_offset` on the free axes)."""
        q = self.log.attitude[self.start]
        return q + np.where(self.free_mask, self.start_offset[:3], 0.0) if self.start_offset else q

    @functools.cached_property
    def euler_rates0(self) -> np.ndarray:
        """Bias-corrected Euler rates at the start (3,) [rad/s], zero on locked axes: a quadratic
        fitted to the START_ROWS rows nearest the start (centred on it where the log allows),
        evaluated at the start row, so that neither noise nor the rig's acceleration biases it
        (plus `start_offset` on the free axes)."""
        rates = start_rates(self.log, self.start) + (np.asarray(self.start_offset[3:]) if self.start_offset else 0.0)
        return np.where(self.free_mask, rates, 0.0)


#: rows of the local quadratic that gives a replay's start rates
START_ROWS = 5


def start_rates(log: Log, row: int) -> np.ndarray:
    """The Euler rates at a row (3,) [rad/s] from a quadratic fitted to the START_ROWS rows nearest
    to it (Savitzky-Golay: unbiased for a constant acceleration, noise reduced about 1.4x)."""
    rates = log.rates if log.rate_kind == "euler_rates" else kinematics.euler_rates_rows(log.attitude, log.rates)
    n = len(rates)
    k = min(START_ROWS, n)
    a = int(min(max(row - k // 2, 0), n - k))
    x = np.arange(a, a + k) - row
    basis = np.vander(x, min(3, k), increasing=True)
    coef, *_ = np.linalg.lstsq(basis, rates[a:a + k], rcond=None)
    return coef[0]


def family(log: Log) -> str:
    """The experiment family of a rig log: from its manifest path (.../OpenLoop/<family>/...),
    else (a CSV log) from its free axes; "other" for the rig's hand-driven motor-less swings."""
    path = log.source.replace("\\", "/")
    for key, name in (("/OpenLoop/Pitch/", "pitch"), ("/OpenLoop/Roll/", "roll"), ("/OpenLoop/Yaw/", "yaw"),
                      ("/OpenLoop/Roll-Pitch/", "roll-pitch"), ("/OpenLoop/3DOF/", "3dof")):
        if key in path:
            return name
    if "/OpenLoop/" in path:
        return "other"
    return {("roll",): "roll", ("pitch",): "pitch", ("yaw",): "yaw", ("roll", "pitch"): "roll-pitch",
            AXES: "3dof"}.get(log.free, "other")


def _mean(x: np.ndarray, n: int) -> np.ndarray:
    k = np.ones(n) / n
    return np.column_stack([np.convolve(x[:, j], k, mode="same") for j in range(x.shape[1])])


def select(log: Log) -> Window | None:
    """The log's window by the rule above, or None when it never moves (or too little).  A log whose
    manifest entry names its window (`window_s`, its `Log.window` narrower than the log) gets that
    window: the user's override of the rule."""
    if tuple(log.window) != (0, len(log.t_s)):
        a, b = log.window
        return Window(log, a, b, "the manifest's window_s", family(log)) if b - a >= MIN_ROWS else None
    t, att, rate = log.t_s, np.degrees(log.attitude), np.degrees(log.rates)
    idx = [AXES.index(a) for a in log.free]
    on = int(np.searchsorted(t, log.motors_on_s - 1e-9))
    if on >= len(t) - MIN_ROWS:
        return None
    exc = np.abs(att[on:, idx] - att[on, idx]).max(axis=1) > EXCURSION_DEG
    if not exc.any():
        return None
    k = on + int(np.argmax(exc))
    m3 = np.abs(_mean(rate[:, idx], 3)).max(axis=1)
    quiet = np.flatnonzero(m3[on:k] < QUIET_DPS)
    a = on + (int(quiet[-1]) if quiet.size else 0)
    stop, why = len(t), "the end"
    if a + int(round(MAX_WINDOW_S / log.sample_time_s)) < stop:
        stop, why = a + int(round(MAX_WINDOW_S / log.sample_time_s)), f"{MAX_WINDOW_S:g} s"
    for i in idx:  # the stops
        if AXES[i] not in STOPS_DEG:
            continue
        lo, hi = STOPS_DEG[AXES[i]]
        armed_lo, armed_hi = not att[a, i] < lo + STOP_MARGIN_DEG, not att[a, i] > hi - STOP_MARGIN_DEG
        for r in range(a, stop):
            v = att[r, i]
            armed_lo = armed_lo or v > lo + STOP_MARGIN_DEG + REARM_DEG
            armed_hi = armed_hi or v < hi - STOP_MARGIN_DEG - REARM_DEG
            if (armed_lo and v < lo + STOP_MARGIN_DEG) or (armed_hi and v > hi - STOP_MARGIN_DEG):
                stop, why = r, f"stop {AXES[i]}"
                break
    for i in idx:  # impacts
        r_ = rate[:, i]
        for r in range(a + 2, stop):
            if abs(r_[r] - r_[r - 2]) > IMPACT_DPS or (np.sign(r_[r]) != np.sign(r_[r - 1])
                                                        and abs(r_[r - 1]) > REVERSAL_DPS):
                stop, why = max(a + 2, r - 3), f"impact {AXES[i]}"
                break
    if stop - a < MIN_ROWS:
        return None
    return Window(log, a, stop, why, family(log))


def segments(w: Window, horizon_s: float | None = HORIZON_S, span_s: float = FIT_SPAN_S) -> list[Window]:
    """What the fit replays of a window: its first span_s cut into consecutive segments of at most
    horizon_s (None: the whole first span_s as one), each replayed from the measured state at its
    first row; a last piece shorter than MIN_ROWS joins the one before."""
    end = min(w.stop, w.start + max(MIN_ROWS, int(round(span_s / w.log.sample_time_s))))
    n = end - w.start if horizon_s is None else max(MIN_ROWS, int(round(horizon_s / w.log.sample_time_s)))
    cuts = list(range(w.start, end, n))
    if len(cuts) > 1 and end - cuts[-1] < MIN_ROWS:
        cuts.pop()
    ends = cuts[1:] + [end]
    return [dataclasses.replace(w, start=a, stop=b + (1 if b < end else 0),
                                ended_by="segment" if b < w.stop else w.ended_by) for a, b in zip(cuts, ends)]
