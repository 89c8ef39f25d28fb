"""Prediction bands from the fit's posterior: an ensemble of twins drawn from it, replayed, and the
band each sample of a prediction falls in.

The fit's posterior is Gaussian in the fitted coordinates (`terms`: log or value per term),
centred on the identified twin with the Gauss-Newton covariance `fit.posterior_covariance` (the
data weighted as the fit weighted them: their error scale set from the best start's misfit). A
band is the central `LEVEL` interval of the ensemble's replays at each row; its coverage is the
fraction of a log's samples after the window's first row (the measured start every replay
shares) inside it. Draws come from one seeded generator: the same file and
seed, the same bands.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from quad3dof.core.errors import InputError
from quad3dof.identification import terms as T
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

    def __post_init__(self) -> None:
        c = np.asarray(self.covariance, dtype=float)
        if self.names != T.NAMES:
            raise InputError("posterior.terms", f"the terms in TERMS order ({', '.join(T.NAMES)})", self.names)
        if c.shape != (len(self.names),) * 2 or not np.all(np.isfinite(c)) or not np.allclose(c, c.T, rtol=1e-9,
                                                                                               atol=1e-15):
            raise InputError("posterior.covariance", f"a finite symmetric {len(self.names)} x {len(self.names)} matrix",
                             f"shape {c.shape}")
        if np.linalg.eigvalsh(c).min() < -1e-9 * max(1.0, float(np.abs(c).max())):
            raise InputError("posterior.covariance", "a positive semi-definite matrix", "a negative eigenvalue")


def draws(p: RigParameters, posterior: Posterior, prior: T.Prior, n: int = DRAWS, seed: int = SEED
          ) -> list[RigParameters]:
    """n twins drawn from the posterior about p, each made physical (`terms.physical`: inside the
    bounds, a rigid body's inertia)."""
    z0 = T.to_z(T.to_vector(p))
    vals, vecs = np.linalg.eigh(np.asarray(posterior.covariance, dtype=float))
    root = vecs * np.sqrt(np.clip(vals, 0.0, None))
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
