"""Closed-loop measures a control engineer reads off one axis of a run or a log: per set-point
step the overshoot, rise and settling time (python-control's `step_info` on the step normalised
to a unit step), the steady-state offset before the next step, and a limit cycle's amplitude and
period in the held parts (zero crossings with hysteresis, so noise is not a cycle).

Inputs are one axis's times [s], set-point [deg] and angle [deg]; the steps are where the
set-point changes by at least `MIN_STEP_DEG`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

MIN_STEP_DEG = 2.0  # [deg] a smaller set-point change is not a step (AHRS noise is 0.05 deg)
SETTLE_FRAC, SETTLE_MIN_DEG = 0.05, 0.5  # the settling band: 5 % of the step, at least 0.5 deg (twin.metrics)
STEADY_FRAC = 0.25  # the steady-state offset: the last quarter of a step's hold
HYSTERESIS_MIN_DEG = 0.1  # [deg] a limit cycle's half-swing must pass this (and 2 noise sigmas)
MIN_CYCLES = 3  # a limit cycle: at least this many whole periods ...
PERIOD_SPREAD = 0.35  # ... whose lengths vary by at most this fraction (their std over their median)


@dataclasses.dataclass(frozen=True)
class Step:
    """One set-point step and the response to it.

    Attributes:
        t_s: the step's time [s]; step_deg: the set-point change [deg]; hold_s: how long the new
            set-point holds [s].
        overshoot_percent: the peak beyond the new set-point, in % of the step (0: none; NaN: the
            response is not finite, a diverged run).
        rise_time_s: 10 % to 90 % of the step [s] (None: never reached 90 %).
        settling_time_s: until the angle stays within 5 % of the step (at least 0.5 deg) of the
            new set-point [s] (None: not within the hold).
        offset_deg: mean angle minus set-point over the hold's last quarter [deg].
    """

    t_s: float
    step_deg: float
    hold_s: float
    overshoot_percent: float
    rise_time_s: float | None
    settling_time_s: float | None
    offset_deg: float


@dataclasses.dataclass(frozen=True)
class LimitCycle:
    """A sustained oscillation about the set-point: amplitude_deg half its swing [deg], period_s [s],
    cycles the whole periods seen."""

    amplitude_deg: float
    period_s: float
    cycles: int


@dataclasses.dataclass(frozen=True)
class AxisResponse:
    """One axis's closed-loop measures.

    Attributes:
        steps: each set-point step, in time order.
        offset_deg: mean angle minus set-point over the last quarter of the longest hold (of the
            whole run, for a regulation): the steady-state offset [deg].
        limit_cycle: the oscillation in the held parts (the second half of each hold), or None.
    """

    steps: tuple[Step, ...]
    offset_deg: float
    limit_cycle: LimitCycle | None


def _validate(t_s: np.ndarray, ref_deg: np.ndarray, y_deg: np.ndarray) -> None:
    if not (t_s.ndim == ref_deg.ndim == y_deg.ndim == 1 and len(t_s) == len(ref_deg) == len(y_deg)):
        raise ValueError(f"t_s, ref_deg, y_deg: expected three 1-D arrays of one length, found shapes "
                         f"{t_s.shape}, {ref_deg.shape}, {y_deg.shape}")
    if len(t_s) < 4 or not np.all(np.diff(t_s) > 0):
        raise ValueError("t_s: expected at least 4 increasing times")


def step_edges(ref_deg: np.ndarray, min_step_deg: float = MIN_STEP_DEG) -> np.ndarray:
    """Rows where the set-point has just changed by at least min_step_deg (the first row of each
    new set-point)."""
    return np.flatnonzero(np.abs(np.diff(ref_deg)) >= min_step_deg) + 1


def step(t_s: np.ndarray, ref_deg: np.ndarray, y_deg: np.ndarray, start: int, stop: int) -> Step:
    """The response over rows [start, stop) to the set-point change at `start`."""
    import control  # python-control: only the compare path pays for its import

    size = float(ref_deg[start] - ref_deg[start - 1])
    t = t_s[start:stop] - t_s[start]
    unit = (y_deg[start:stop] - ref_deg[start - 1]) / size  # 0 before, 1 at the new set-point
    tail = max(1, int(round(STEADY_FRAC * len(t))))
    offset = float(np.mean(y_deg[stop - tail:stop] - ref_deg[stop - tail:stop]))
    if not np.all(np.isfinite(unit)):  # a diverged run: no measure of it
        return Step(float(t_s[start]), size, float(t[-1]), math.nan, None, None, offset)
    band = max(SETTLE_FRAC, SETTLE_MIN_DEG / abs(size))
    outside = np.flatnonzero(np.abs(unit - 1.0) > band)
    if outside.size == 0:
        settled: float | None = 0.0
    elif outside[-1] == len(unit) - 1:
        settled = None  # still outside its band at the hold's end
    else:
        settled = float(t[outside[-1] + 1])  # step_info's SettlingTime, which assumes it settles
    if not np.any(unit >= 0.9):  # never rose to 90 % (step_info would index a crossing that is not there)
        return Step(float(t_s[start]), size, float(t[-1]), 0.0, None, settled, offset)
    # positional: python-control 0.10.1 names them T and yfinal, 0.10.2 timepts and final_output
    info = control.step_info(unit, t, None, 1.0, SettlingTimeThreshold=band)
    return Step(float(t_s[start]), size, float(t[-1]), float(max(0.0, 100.0 * (unit.max() - 1.0))),
                float(info["RiseTime"]), settled, offset)


def limit_cycle(t_s: np.ndarray, e_deg: np.ndarray, noise_deg: float = 0.0) -> LimitCycle | None:
    """A sustained oscillation of the error e_deg (n,) [deg] about its mean, or None.

    Crossings count with hysteresis h = max(0.1 deg, 2 noise_deg, a quarter of e's spread), so
    noise never makes a cycle; a cycle is an upward crossing to the next; a limit cycle needs
    MIN_CYCLES of them of steady length (PERIOD_SPREAD)."""
    e = e_deg - np.mean(e_deg)
    h = max(HYSTERESIS_MIN_DEG, 2.0 * noise_deg, 0.25 * float(np.std(e)))
    ups, state = [], 0
    for k, v in enumerate(e):
        if v > h and state <= 0:
            if state < 0:
                ups.append(k)
            state = 1
        elif v < -h:
            state = -1
    if len(ups) < MIN_CYCLES + 1:
        return None
    periods = np.diff(t_s[ups])
    median = float(np.median(periods))
    if float(np.std(periods)) > PERIOD_SPREAD * median:
        return None
    swings = [float(np.ptp(e[a:b])) / 2.0 for a, b in zip(ups[:-1], ups[1:])]
    return LimitCycle(float(np.median(swings)), median, len(periods))


def axis_response(t_s: np.ndarray, ref_deg: np.ndarray, y_deg: np.ndarray, noise_deg: float = 0.0) -> AxisResponse:
    """Every measure of one axis: t_s (n,) [s], ref_deg and y_deg (n,) [deg]; noise_deg the
    angle noise's sigma [deg], if known (it raises the limit cycle's hysteresis).

    Raises:
        ValueError: the arrays are not three 1-D arrays of one length, or the times do not increase.
    """
    t_s, ref_deg, y_deg = (np.asarray(a, dtype=float) for a in (t_s, ref_deg, y_deg))
    _validate(t_s, ref_deg, y_deg)
    bounds = [0, *step_edges(ref_deg).tolist(), len(t_s)]
    steps = tuple(step(t_s, ref_deg, y_deg, a, b) for a, b in zip(bounds[1:-1], bounds[2:]) if b - a >= 4)
    e = y_deg - ref_deg
    # each hold's second half on its own: the jump from one hold to the next is no cycle
    halves = [((a + b) // 2, b) for a, b in zip(bounds[:-1], bounds[1:]) if b - (a + b) // 2 >= 8]
    found = [c for c in (limit_cycle(t_s[a:b], e[a:b], noise_deg) for a, b in halves) if c is not None]
    lc = None
    if found:
        best = max(found, key=lambda c: c.cycles)
        lc = LimitCycle(best.amplitude_deg, best.period_s, sum(c.cycles for c in found))
    a, b = max(zip(bounds[:-1], bounds[1:]), key=lambda ab: ab[1] - ab[0])  # the longest hold
    tail = max(1, int(round(STEADY_FRAC * (b - a))))
    return AxisResponse(steps, float(np.mean(e[b - tail:b])), lc)
