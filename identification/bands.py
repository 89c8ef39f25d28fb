"""Prediction bands from the fit's posterior: an ensemble of twins drawn from it, replayed, and the
band each sample of a prediction falls in.

The fit's posterior is Gaussian in the fitted coordinates (`terms`: log or value per term),
centred on the identified twin with the Gauss-Newton covariance `fit.posterior_covariance` (the
data weighted as the fit weighted them: their error scale set from the best start's misfit). A
band is the central `LEVEL` interval of the ensemble's replays at each row; its coverage is the
fraction of a log's samples after the window's first row (the measured start every replay
shares) inside it. Draws come from one seeded generator: the same file and
seed, the same bands.

The Gauss-Newton covariance holds the terms' uncertainty under the fit's error model, not the
error of the model class (no twin replays a rig exactly), so its bands alone are too narrow.  The
fit calibrates them (`calibration_scale`): the factor on the posterior's spread that puts `LEVEL`
of the training windows' samples, replayed whole (past the fitted span), inside the band.  The
factor is part of the posterior (`Posterior.band_scale`, the rig file's
`[identification.posterior] band_scale`).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence

import numpy as np

from quad3dof.core.errors import InputError
from quad3dof.identification import terms as T
from quad3dof.twin.variants import AXES
from quad3dof.twin.calibration import RigParameters

LEVEL = 0.9  # the band's central probability [-]
DRAWS = 32  # twins in the ensemble (the band's quantiles from 32 replays: within a few % of the level)
SEED = 0  # the default generator seed of the draws


@dataclasses.dataclass(frozen=True)
class Posterior:
    """The fit's posterior: covariance (n, n) of the terms `names` (TERMS order) in their fitted
    coordinates (log of the value for a log term, else the value [its unit])."""

    names: tuple[str, ...]
    covariance: np.ndarray
    #: the factor on the posterior's spread (sd) of the draws, from `calibration_scale` [-]
    band_scale: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.band_scale, bool) or not (isinstance(self.band_scale, (int, float))
                                                     and MIN_SCALE <= self.band_scale <= MAX_SCALE):
            raise InputError("posterior.band_scale", f"a factor in [{MIN_SCALE}, {MAX_SCALE}]", self.band_scale)
        c = np.asarray(self.covariance, dtype=float)
        if self.names != T.NAMES:
            raise InputError("posterior.terms", f"the terms in TERMS order ({', '.join(T.NAMES)})", self.names)
        if c.shape != (len(self.names),) * 2 or not np.all(np.isfinite(c)) or not np.allclose(c, c.T, rtol=1e-9,
                                                                                               atol=1e-15):
            raise InputError("posterior.covariance", f"a finite symmetric {len(self.names)} x {len(self.names)} matrix",
                             f"shape {c.shape}")
        if np.linalg.eigvalsh(c).min() < -1e-9 * max(1.0, float(np.abs(c).max())):
            raise InputError("posterior.covariance", "a positive semi-definite matrix", "a negative eigenvalue")


#: the range of the calibration factor: below, the bands would be narrower than the terms' own
#: uncertainty; above, the draws leave the region where the spread scales the band [-]
MIN_SCALE = 1.0
MAX_SCALE = 10.0
#: the ratio a sample outside a band of no width gets: beyond any factor [-]
OUTSIDE = 10.0 * MAX_SCALE


def draws(p: RigParameters, posterior: Posterior, prior: T.Prior, n: int = DRAWS, seed: int = SEED
          ) -> list[RigParameters]:
    """n twins drawn from the posterior about p (its spread times `band_scale`), each made physical
    (`terms.physical`: inside the bounds, a rigid body's inertia)."""
    z0 = T.to_z(T.to_vector(p))
    vals, vecs = np.linalg.eigh(np.asarray(posterior.covariance, dtype=float))
    root = posterior.band_scale * vecs * np.sqrt(np.clip(vals, 0.0, None))
    eps = np.random.default_rng(seed).standard_normal((n, len(z0)))
    out = []
    for e in eps:
        x = T.physical(T.from_z(z0 + root @ e), prior)
        out.append(T.from_vector(x, p))
    return out


#: a row's band needs this share of the replays finite: a diverged draw is an extreme one, and
#: quantiles of the survivors alone would narrow the band where it is widest [-]
MIN_FINITE = 0.95


def band(replays: list[np.ndarray], level: float = LEVEL) -> tuple[np.ndarray, np.ndarray]:
    """The central `level` interval at each row and axis of an ensemble's replays of one window
    (each (rows, 3)): (low, high), each (rows, 3); NaN where fewer than MIN_FINITE of the replays
    are finite.  Weibull's plotting positions (k / (n + 1)): a new sample of the replays'
    distribution falls inside with probability `level` for any ensemble size (the default linear
    quantiles of 32 draws hold 85 %)."""
    stack = np.stack(replays)
    finite = np.isfinite(stack).sum(axis=0)
    a = (1.0 - level) / 2.0
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: NaN, masked below anyway
        lo = np.nanquantile(stack, a, axis=0, method="weibull")
        hi = np.nanquantile(stack, 1.0 - a, axis=0, method="weibull")
    few = finite < MIN_FINITE * len(replays)
    lo[few], hi[few] = np.nan, np.nan
    return lo, hi


def coverage(logged: np.ndarray, low: np.ndarray, high: np.ndarray) -> float:
    """The fraction of logged samples (rows,) inside [low, high] (a NaN band holds none)."""
    inside = (logged >= low) & (logged <= high)
    return float(np.mean(inside)) if len(logged) else float("nan")


def axis_coverage(logged: np.ndarray, low: np.ndarray, high: np.ndarray, free: Sequence[str]) -> dict[str, float]:
    """Per free axis, the fraction of a prediction's logged rows (rows, 3) [rad] inside its band
    (low, high, each (rows, 3)) after row 0 (the measured start every replay shares: not a
    prediction)."""
    return {a: coverage(logged[1:, j], low[1:, j], high[1:, j]) for j, a in enumerate(AXES) if a in free}


def calibration_scale(logged: Sequence[np.ndarray], replays: Sequence[Sequence[np.ndarray]],
                      level: float = LEVEL) -> float:
    """The factor on the posterior's spread that puts `level` of the logged samples inside the band.

    Args:
        logged: per window, the logged angles (rows, k) of its free axes after the first row [rad].
        replays: per window, the ensemble's replays at unit spread, each (rows, k) like its log [rad].

    To first order a draw's departure from the ensemble's median scales with the spread, so at a
    factor s the band is median + s (edge - median); a sample is inside when s is at least its
    departure over the half-band on its side.  The factor is the `level` quantile of those ratios
    over every sample with a band (a row where too many draws diverged has none at any factor, and is
    left out), within [MIN_SCALE, MAX_SCALE].

    Raises:
        InputError: no logged sample (field "logged"), or replays unlike their logs (field "replays").
    """
    if len(logged) != len(replays):
        raise InputError("replays", f"one ensemble per window ({len(logged)})", len(replays))
    ratios = []
    for y, runs in zip(logged, replays):
        if not runs or any(np.shape(r) != np.shape(y) for r in runs):
            raise InputError("replays", f"replays shaped like their log {np.shape(y)}",
                             sorted({np.shape(r) for r in runs}) if runs else "none")
        lo, hi = band(list(runs), level)
        with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: a NaN band, outside
            mid = np.nanmedian(np.stack(runs), axis=0)
            half = np.where(y >= mid, hi - mid, mid - lo)
            r = np.abs(y - mid) / half
        r = np.where(np.abs(y - mid) == 0, 0.0, r)
        has_band = np.isfinite(lo) & np.isfinite(hi) & np.isfinite(y)
        ratios.append(np.where(np.isfinite(r), np.minimum(r, OUTSIDE), OUTSIDE)[has_band])
    if not ratios or not sum(len(r) for r in ratios):
        raise InputError("logged", "one or more logged samples with a band", "none")
    return float(np.clip(np.quantile(np.concatenate(ratios), level), MIN_SCALE, MAX_SCALE))
