"""How a replay matches a log: per window (`LogScore`, the NRMSE fit and RMSE per free axis),
per family and axis, and by the reference fit's moving-axes rule.

shared/rig-data/reference-fit.md scores a free axis by its NRMSE fit, 100 (1 - |y - y_hat| /
|y - mean(y)|), and notes that axes moving less than about 10 deg in a window are better judged
by RMSE: there a sub-degree error gives a strongly negative fit.  The reference's held-out 3-DoF
score (54 %) is the mean fit over such moving axes.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from quad3dof.identification.windows import Window
from quad3dof.twin.logio import Log
from quad3dof.twin.variants import AXES
from quad3dof.core.errors import InputError

#: an axis whose logged angle moves at least this far in its window is scored by its NRMSE fit, the
#: others by RMSE [deg] (reference-fit.md: "axes that move less than about 10 deg")
MOVING_DEG = 10.0


def nrmse_fit(measured: np.ndarray, model: np.ndarray) -> float:
    """The "compare" fit of system identification: 100 (1 - |y - y_hat| / |y - mean(y)|) [%]."""
    den = np.linalg.norm(measured - measured.mean())
    return float(100.0 * (1.0 - np.linalg.norm(measured - model) / den)) if den > 0 else float("nan")


@dataclasses.dataclass(frozen=True)
class LogScore:
    """How a model's angles match a log over a row range, per free axis.

    Attributes:
        path: the log.
        window_s: first and last time of the range [s].
        fit_percent: NRMSE fit, 100 (1 - |y - y_hat| / |y - mean(y)|) [%].
        rmse_deg: RMSE of the angle [deg].
        peak_deg: largest |error| of the angle [deg].
        travel_deg: how far the logged angle moves over the range, max - min [deg].
    """

    path: str
    window_s: tuple[float, float]
    fit_percent: dict[str, float]
    rmse_deg: dict[str, float]
    peak_deg: dict[str, float]
    travel_deg: dict[str, float] = dataclasses.field(default_factory=dict)

    @classmethod
    def of(cls, log: Log, rows: slice | np.ndarray, predicted: np.ndarray) -> LogScore:
        """The score of predicted angles (n, >= 3) [rad] against the log's rows (a slice or mask)."""
        y_all = log.attitude[rows]
        t = log.t_s[rows]
        fit, rmse, peak, travel = {}, {}, {}, {}
        for j, axis in enumerate(AXES):
            if axis in log.free and len(y_all):
                y, e = y_all[:, j], y_all[:, j] - predicted[:, j]
                fit[axis] = nrmse_fit(y, predicted[:, j])
                rmse[axis] = float(np.degrees(np.sqrt(np.mean(e**2))))
                peak[axis] = float(np.degrees(np.max(np.abs(e))))
                travel[axis] = float(np.degrees(np.ptp(y)))
        window = (float(t[0]), float(t[-1])) if len(t) else (math.nan, math.nan)
        return cls(log.source, window, fit, rmse, peak, travel)


def family_means(windows: Sequence[Window], scores: Sequence[LogScore]) -> dict[str, dict[str, float]]:
    """Mean NRMSE fit [%] per family and free axis (the axes the family's rig frees).  Nothing is
    dropped: a window whose replay failed (a fit that is not finite) makes its family's mean nan."""
    out: dict[str, dict[str, list[float]]] = {}
    for w, s in zip(windows, scores):
        for axis, v in s.fit_percent.items():
            out.setdefault(w.family, {}).setdefault(axis, []).append(v)
    return {f: {a: float(np.mean(v)) for a, v in axes.items()} for f, axes in out.items()}


@dataclasses.dataclass(frozen=True)
class MovingScore:
    """A set of windows scored by the moving-axes rule.

    Attributes:
        moving_deg: the travel from which an axis counts as moving [deg].
        fit_percent: mean NRMSE fit over the moving (window, axis) pairs [%]; nan when there is none.
        moving: (window path, axis) of each moving pair, in window order.
        rmse_deg: mean RMSE over the other free pairs [deg]; nan when there is none.
        still: (window path, axis) of each of those.
    """

    moving_deg: float
    fit_percent: float
    moving: tuple[tuple[str, str], ...]
    rmse_deg: float
    still: tuple[tuple[str, str], ...]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.moving_deg) and self.moving_deg > 0):
            raise InputError("moving_deg", "a travel > 0 [deg]", self.moving_deg)

    def text(self) -> str:
        """One line: the moving axes' mean fit and the others' mean RMSE."""
        head = (f"axes moving >= {self.moving_deg:g} deg: mean fit {self.fit_percent:.1f} % over {len(self.moving)}"
                if self.moving else f"no axis moves {self.moving_deg:g} deg")
        tail = f"; the {len(self.still)} that move less: mean RMSE {self.rmse_deg:.2f} deg" if self.still else ""
        return head + tail


def moving_score(scores: Sequence[LogScore], moving_deg: float = MOVING_DEG) -> MovingScore:
    """The moving-axes rule over per-window scores (each carrying the logged travel per axis).
    Nothing is dropped: a pair whose replay failed (a fit that is not finite) makes its mean nan.

    Raises:
        InputError: moving_deg not > 0 (field "moving_deg"); a score without travel_deg (field "travel_deg").
    """
    moving, still, fits, rmses = [], [], [], []
    for s in scores:
        for axis, f in s.fit_percent.items():
            if axis not in s.travel_deg:
                raise InputError("travel_deg", f"the logged travel of {axis} in {s.path}", "missing")
            if s.travel_deg[axis] >= moving_deg:
                moving.append((s.path, axis))
                fits.append(f)
            else:
                still.append((s.path, axis))
                rmses.append(s.rmse_deg[axis])
    return MovingScore(moving_deg, float(np.mean(fits)) if fits else math.nan, tuple(moving),
                       float(np.mean(rmses)) if rmses else math.nan, tuple(still))
