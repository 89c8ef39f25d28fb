"""Fit windows of open-loop rig logs, by the rule of shared/rig-data/reference-fit.md.

A window starts at motion onset: the last quiescent row (every free Euler rate's centred
3-row mean below QUIET_DPS) before the first excursion of more than EXCURSION_DEG from the
attitude at motors-on.  It ends one row before the first of: a free roll or pitch angle
within STOP_MARGIN_DEG of a stop (a stop the axis starts in is disarmed until the angle has
left it by REARM_DEG), an impact (a free rate changes by more than IMPACT_DPS within two
rows, or reverses sign from above REVERSAL_DPS; the window ends three rows earlier), a
stall (STALL_ROWS rows with every 5-row mean rate below STALL_DPS), a collapse of the
dominant rate below COLLAPSE_FRACTION of its running peak for 3 rows (once the peak passed
COLLAPSE_PEAK_DPS, a guard the reference does not state: a window does not end on the noise of
its first rows), the log's end, or
MAX_WINDOW_S; fits use windows truncated to FIT_WINDOW_S (they generalize better).

Moving a start by one row moves a short window's score by up to 16 points (two rows: 28, on
the 3-DoF runs), so this rule is fixed here and used by the fit and the scores alike.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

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
STALL_ROWS = 10
STALL_DPS = 2.0
COLLAPSE_FRACTION = 0.3
COLLAPSE_PEAK_DPS = 10.0
MAX_WINDOW_S = 5.0
FIT_WINDOW_S = 1.0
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
        ended_by: what ended it ("stop roll", "impact pitch", "stall", "collapse", "1 s", ...).
        family: the experiment family (pitch, roll, yaw, roll-pitch, 3dof, other).
    """

    log: Log
    start: int
    stop: int
    ended_by: str
    family: str

    @property
    def rows(self) -> int:
        return self.stop - self.start

    @property
    def free_mask(self) -> np.ndarray:
        """(3,) True on the free axes."""
        return np.array([a in self.log.free for a in AXES])

    @property
    def attitude0(self) -> np.ndarray:
        """The measured angles at the start (3,) [rad]."""
        return self.log.attitude[self.start]

    @property
    def euler_rates0(self) -> np.ndarray:
        """Bias-corrected Euler rates at the start, the mean of the rows around it (3,) [rad/s],
        zero on locked axes."""
        lg = self.log
        rates = lg.rates if lg.rate_kind == "euler_rates" else kinematics.euler_rates_rows(lg.attitude, lg.rates)
        mean = rates[max(self.start - 1, 0):self.start + 2].mean(axis=0)
        return np.where(self.free_mask, mean, 0.0)

    def weights(self) -> np.ndarray:
        """(3,) residual weight per axis, 1 / (sqrt(n) max(std(y), WEIGHT_FLOOR_DEG)), 0 when locked."""
        y = self.log.attitude[self.start:self.stop]
        floor = math.radians(WEIGHT_FLOOR_DEG)
        return np.where(self.free_mask, 1.0 / (math.sqrt(self.rows) * np.maximum(y.std(axis=0), floor)), 0.0)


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


def select(log: Log, max_s: float | None = FIT_WINDOW_S) -> Window | None:
    """The log's window by the rule above, or None when it never moves (or too little)."""
    t, att, rate = log.t_s, np.degrees(log.attitude), np.degrees(log.rates)
    idx = [AXES.index(a) for a in log.free]
    on = int(np.searchsorted(t, log.motors_on_s))
    if on >= len(t) - MIN_ROWS:
        return None
    exc = np.abs(att[on:, idx] - att[on, idx]).max(axis=1) > EXCURSION_DEG
    if not exc.any():
        return None
    k = on + int(np.argmax(exc))
    m3 = np.abs(_mean(rate[:, idx], 3)).max(axis=1)
    quiet = np.flatnonzero(m3[on:k] < QUIET_DPS)
    a = on + (int(quiet[-1]) if quiet.size else 0)
    stop, why = min(len(t), a + int(round(MAX_WINDOW_S / log.sample_time_s))), f"{MAX_WINDOW_S:g} s or the end"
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
    low = (np.abs(_mean(rate[:, idx], 5)) < STALL_DPS).all(axis=1)  # a stall
    count = 0
    for r in range(a + 5, stop):
        count = count + 1 if low[r] else 0
        if count >= STALL_ROWS:
            stop, why = r - STALL_ROWS + 1, "stall"
            break
    seg = np.abs(rate[a:stop][:, idx])  # a collapse of the dominant rate
    if len(seg):
        dom = int(np.argmax(seg.max(axis=0)))
        peak, below = 0.0, 0
        for r in range(len(seg)):
            peak = max(peak, float(seg[r, dom]))
            below = below + 1 if (peak > COLLAPSE_PEAK_DPS and seg[r, dom] < COLLAPSE_FRACTION * peak) else 0
            if below >= 3:
                stop, why = a + r - 2, "collapse"
                break
    if max_s is not None and a + int(round(max_s / log.sample_time_s)) < stop:
        stop, why = a + int(round(max_s / log.sample_time_s)), f"{max_s:g} s"
    if stop - a < MIN_ROWS:
        return None
    return Window(log, a, stop, why, family(log))
