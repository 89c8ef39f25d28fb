"""TCACS: Tabu Continuous Ant Colony System (Karimi, Nobahari and Siarry, Comput. Optim.
Appl. 45, 2010), the tuner of the paper, from the step-by-step description in
`shared/tcacs.md`.

Each variable's pheromone is a normal law centred on the best point so far, along an
orthonormal frame that follows the promising list (a randomised, PCA-like frame, so that
correlated variables are searched along their valleys); bad points form a tabu list whose
balls (one shared radius, adapted every iteration) are not sampled again.

    result = minimize(fun, bounds, n_ants=15, max_iter=10000, tol=1e-4, seed=0)

`fun` takes one point (n,) and returns a float; with `vectorized=True` it takes all ants
of an iteration at once, (k, n) -> (k,), so evaluations can be batched or spread over
processes.  Randomness only through `seed`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import OptimizeResult

SEED_ITERATIONS = 2
SEED_SPACING = 0.7
TABU_SIGMAS = 3.0
MAX_TABU_REJECTIONS = 1000


@dataclasses.dataclass(frozen=True)
class Settings:
    """Reference defaults by dimension (tcacs.md): ants, list sizes, weighting, frame exponent."""

    n_ants: int
    list_size: int
    weighting: str  # "rank" or "roulette"
    a: float
    m: int

    @classmethod
    def for_dimension(cls, n: int, n_ants: int | None = None) -> Settings:
        ants = n_ants if n_ants is not None else (10 if n < 4 else 15)
        return cls(ants, ants, "rank" if n < 4 else "roulette", 1.0 if n < 4 else 0.5, 1 if n < 4 else 2)


def _frame(points: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """Orthonormal rows: directions of promising points drawn with probability ~ |residual|^(2m)."""
    n = points.shape[1]
    res = points - points.mean(axis=0)
    axes = []
    for _ in range(n - 1):
        norms = np.linalg.norm(res, axis=1)
        w = norms ** (2 * m)
        if not np.any(w > 1e-300):
            break
        k = rng.choice(len(res), p=w / w.sum())
        axis = res[k] / norms[k]
        axes.append(axis)
        res = res - np.outer(res @ axis, axis)
    basis = np.array(axes).reshape(-1, n)
    # complete with the orthonormal complement (QR of [basis; I])
    q, _ = np.linalg.qr(np.vstack([basis, np.eye(n)]).T)
    full = q[:, :n].T
    if len(basis):
        signs = np.sign(np.sum(full[: len(basis)] * basis, axis=1))
        full[: len(basis)] *= np.where(signs == 0, 1.0, signs)[:, None]
    return full


def _weights(f: np.ndarray, d: np.ndarray, s: Settings) -> np.ndarray:
    if len(f) == 0:
        return f
    finite = np.isfinite(f)
    if not np.all(finite):  # infeasible points (infinite cost) weigh as the worst feasible one, or uniformly
        f = np.where(finite, f, f[finite].max() if np.any(finite) else 0.0)
    if s.weighting == "rank":
        u = len(f) - np.argsort(np.argsort(f))  # best (lowest f) highest
        v = np.argsort(np.argsort(d)) + 1.0  # farthest highest
    else:
        u = f.max() - f
        v = d - d.min()
        u = np.ones_like(f) if not np.any(u > 0) else u
        v = np.ones_like(d) if not np.any(v > 0) else v
    u = u / u.sum()
    v = v / v.sum()
    w = s.a * u + (1.0 - s.a) * v
    return w / w.sum()


def minimize(fun: Callable, bounds: Sequence[tuple[float, float]], *, n_ants: int | None = None,
             max_iter: int = 10000, tol: float = 1e-4, seed: int | None = None,
             callback: Callable[[OptimizeResult], bool | None] | None = None, vectorized: bool = False,
             max_nfev: int | None = None) -> OptimizeResult:
    """Minimize over a box with TCACS.

    Args:
        fun: objective of one point (n,) -> float, or of all ants (k, n) -> (k,) when vectorized.
        bounds: (low, high) per variable.
        n_ants: ants (evaluations) per iteration; default 10 for n < 4, else 15.
        max_iter: iteration budget.
        tol: stop when every promising point is within tol of the best (per coordinate).
        seed: seed of the random generator.
        callback: called after each iteration with an OptimizeResult (x, fun, nfev, nit);
            returning True stops the search.
        vectorized: fun takes a (k, n) array.
        max_nfev: evaluation budget (None: max_iter * n_ants).

    Returns:
        scipy.optimize.OptimizeResult with x, fun, nfev, nit, success, status (0: converged
        to tol, 1: budget spent, 2: stopped by the callback) and message.
    """
    b = np.asarray(bounds, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or not np.all(np.isfinite(b)) or not np.all(b[:, 1] > b[:, 0]):
        raise ValueError(f"bounds must be (low, high) pairs with low < high, got {np.asarray(bounds).tolist()}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be > 0, got {tol!r}")
    lo, hi = b[:, 0], b[:, 1]
    n = len(b)
    s = Settings.for_dimension(n, n_ants)
    if s.n_ants < 2:
        raise ValueError(f"n_ants must be >= 2, got {s.n_ants}")
    budget = max_nfev if max_nfev is not None else max_iter * s.n_ants
    rng = np.random.default_rng(seed)

    def evaluate(xs: np.ndarray) -> np.ndarray:
        vals = np.asarray(fun(xs), dtype=float).reshape(-1) if vectorized else np.array([float(fun(x)) for x in xs])
        if vals.shape != (len(xs),):
            raise ValueError(f"fun returned {vals.shape} values for {len(xs)} points")
        return np.where(np.isfinite(vals), vals, np.inf)

    x_best, f_best = None, np.inf
    p_x, p_f = np.zeros((0, n)), np.zeros(0)
    t_x, t_f = np.zeros((0, n)), np.zeros(0)
    radius = np.inf
    frame = np.eye(n)
    sigma = 4.0 * (hi - lo)
    nfev, nit = 0, 0
    status, message = 1, "the evaluation budget is spent"
    d0 = (SEED_SPACING * float(np.prod(hi - lo)) / s.n_ants) ** (1.0 / n)
    rejections = 0
    while nit < max_iter and nfev < budget:
        k_ants = min(s.n_ants, budget - nfev)
        ants = np.empty((k_ants, n))
        if nit < SEED_ITERATIONS:
            for i in range(k_ants):
                for _ in range(1000):
                    x = lo + rng.random(n) * (hi - lo)
                    if i == 0 or np.min(np.linalg.norm(ants[:i] - x, axis=1)) >= d0:
                        break
                ants[i] = x
        else:
            for i in range(k_ants):
                while True:
                    x = x_best + (sigma * rng.standard_normal(n)) @ frame
                    if np.any(x < lo) or np.any(x > hi):
                        continue  # redrawn whole, never clipped
                    if (len(t_x) and rejections < MAX_TABU_REJECTIONS
                            and np.min(np.linalg.norm(t_x - x, axis=1)) < radius):
                        rejections += 1
                        continue
                    rejections = 0
                    break
                ants[i] = x
        vals = evaluate(ants)
        nfev += k_ants
        nit += 1
        j = int(np.argmin(vals))
        if vals[j] < f_best or x_best is None:
            x_best, f_best = ants[j].copy(), float(vals[j])
        if nit >= SEED_ITERATIONS:
            pool_x = np.vstack([ants, p_x, t_x])
            pool_f = np.concatenate([vals, p_f, t_f])
            order = np.argsort(pool_f, kind="stable")
            keep = order[: s.list_size]
            p_x, p_f = pool_x[keep], pool_f[keep]
            rest = order[s.list_size:]
            z = (pool_x[rest] - x_best) @ frame.T
            near = np.all(np.abs(z) <= TABU_SIGMAS * sigma, axis=1)
            cand = rest[near]
            worst = cand[np.argsort(pool_f[cand], kind="stable")[::-1][: s.list_size]]
            t_x, t_f = pool_x[worst], pool_f[worst]
            if len(t_x) and len(p_x):
                dist = np.linalg.norm(p_x[:, None, :] - t_x[None, :, :], axis=2)
                radius = 0.25 * float(dist.min())
            else:
                radius = np.inf
            frame = _frame(p_x, s.m, rng) if len(p_x) > 1 else np.eye(n)
            others = np.array([k for k in range(len(p_x)) if not np.array_equal(p_x[k], x_best)], dtype=int)
            if len(others):
                zk = (p_x[others] - x_best) @ frame.T
                w = _weights(p_f[others], np.linalg.norm(p_x[others] - x_best, axis=1), s)
                sigma = np.sqrt(np.sum(w[:, None] * zk**2, axis=0))
            if len(p_x) >= s.list_size and np.all(np.abs(p_x - x_best) <= tol):
                status, message = 0, f"every promising point is within tol = {tol:g} of the best"
        if callback is not None:
            if callback(OptimizeResult(x=x_best.copy(), fun=f_best, nfev=nfev, nit=nit)):
                status, message = 2, "stopped by the callback"
        if status in (0, 2):
            break
    return OptimizeResult(x=x_best, fun=f_best, nfev=nfev, nit=nit, success=status == 0, status=status,
                          message=message)
