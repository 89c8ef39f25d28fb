"""Matrix checks shared by the designs: each argument validated once, by name."""

from __future__ import annotations

import math

import numpy as np


def matrix(value, shape: tuple[int, int], name: str) -> np.ndarray:
    """A finite float matrix of the given shape, or ValueError naming the argument."""
    m = np.atleast_2d(np.asarray(value, dtype=float))
    if m.shape != shape or not np.all(np.isfinite(m)):
        raise ValueError(f"{name} must be a finite {shape} matrix, got {np.asarray(value).tolist()}")
    return m


def weight(value, n: int, name: str, definite: bool = False) -> np.ndarray:
    """A symmetric PSD (or PD) weight from n diagonal entries or an (n, n) matrix."""
    q = np.asarray(value, dtype=float)
    if q.ndim == 0:
        q = q.reshape(1)
    if q.ndim == 1:
        q = np.diag(q)
    q = matrix(q, (n, n), name)
    if not np.allclose(q, q.T, rtol=1e-12, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {q.tolist()}")
    eig = np.linalg.eigvalsh(q)
    if definite and not eig.min() > 0:
        raise ValueError(f"{name} must be positive definite, got eigenvalues {eig.tolist()}")
    if eig.min() < -1e-12 * max(1.0, abs(eig).max()):
        raise ValueError(f"{name} must be positive semi-definite, got eigenvalues {eig.tolist()}")
    return q


def three(values, name: str, strict: bool) -> tuple[float, float, float]:
    """Three finite numbers, each > 0 (strict) or >= 0, for (roll, pitch, yaw)."""
    v = tuple(float(x) for x in values)
    if len(v) != 3 or not all(math.isfinite(x) and (x > 0 if strict else x >= 0) for x in v):
        raise ValueError(f"{name} must be 3 finite numbers {'>' if strict else '>='} 0, got {values!r}")
    return v


def positive(value: float, name: str) -> float:
    """A finite positive scalar."""
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def controllability_defect(a: np.ndarray, b: np.ndarray) -> tuple[int, np.ndarray | None]:
    """Rank of the controllability matrix and, when deficient, a left-null direction (unit vector)."""
    n = a.shape[0]
    blocks = [b]
    for _ in range(n - 1):
        blocks.append(a @ blocks[-1])
    c = np.hstack(blocks)
    u, s, _ = np.linalg.svd(c)
    tol = max(c.shape) * np.finfo(float).eps * (s[0] if s.size else 1.0) * 1e3
    rank = int(np.sum(s > tol))
    return rank, (u[:, -1] if rank < n else None)
