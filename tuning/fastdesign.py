"""Compiled sampled-loop designs for the tuner: one channel's DARE in microseconds.

The tuner designs a controller for every candidate.  Through scipy
(`control.game.dlqir_dg`, `control.lqr.dlqir`) one design of the three channels costs a few
milliseconds, as much as the compiled closed-loop run it scores.  Here the same designs run
compiled, for a single-input channel x[k+1] = A x + b u (+ b d):

- the discrete Riccati equation is solved by the structured doubling algorithm (SDA; Chu,
  Fan and Lin, Linear Algebra Appl. 396, 2005), which converges quadratically to the
  stabilizing solution when one exists;
- the game with the disturbance on the control input (B_d = B, the paper's case) has
  G = b b' (1/R - 1/R_d): stacking [b, b] with weight diag(R, -R_d) as in
  `control.game._solve` gives the same Riccati equation;
- the saddle-point gains are those of `control.game._finish` in closed form,
  K = R_d / D b'XA and K_d = R / D b'XA with D = R R_d + b'Xb (R_d - R), and the same
  checks: X positive semi-definite, R_d - b'Xb > 0 (the disturbance's problem concave),
  the worst-case loop and the nominal loop A - b K stable.

`tests/test_tune.py` checks these gains against the scipy designs.
"""

from __future__ import annotations

import numba
import numpy as np

SDA_TOL = 1e-13  # relative change of X that ends the doubling
SDA_MAXIT = 60  # doublings (quadratic convergence: about 10 suffice)


@numba.njit(cache=True)
def _spectral_radius(m):
    return np.max(np.abs(np.linalg.eigvals(m.astype(np.complex128))))


@numba.njit(cache=True)
def _sda(a, g, h):
    """X of X = A'XA - A'X b (..)^-1 b'XA + H, with G = b R_eff^-1 b'; (X, converged)."""
    n = a.shape[0]
    eye = np.eye(n)
    ak, gk, hk = a.copy(), g.copy(), h.copy()
    for _ in range(SDA_MAXIT):
        w = eye + gk @ hk
        wa = np.linalg.solve(w, ak)
        wg = np.linalg.solve(w, gk)
        h_new = hk + ak.T @ (hk @ wa)
        g_new = gk + ak @ wg @ ak.T
        ak = ak @ wa
        change = np.max(np.abs(h_new - hk))
        scale = np.max(np.abs(h_new))
        hk, gk = h_new, (g_new + g_new.T) * 0.5
        if not np.isfinite(scale):
            return hk, False
        if change <= SDA_TOL * max(1.0, scale):
            return (hk + hk.T) * 0.5, True
    return (hk + hk.T) * 0.5, False


@numba.njit(cache=True)
def channel_gain(a, b, q, r, r_d):
    """One channel's sampled-loop gain K (n,) or an empty array when infeasible/unstable.

    Args:
        a: (n, n) discrete state matrix.
        b: (n,) discrete input column.
        q: (n,) diagonal state weights.
        r: control weight.
        r_d: disturbance weight; 0 for the plain LQR (no game).
    """
    fail = np.empty(0)
    inv_r = 1.0 / r - (1.0 / r_d if r_d > 0.0 else 0.0)
    if inv_r <= 0.0:
        return fail
    g = np.outer(b, b) * inv_r
    x, ok = _sda(a, g, np.diag(q))
    if not ok:
        return fail
    if np.min(np.linalg.eigvalsh(x)) < -1e-9 * max(1.0, np.max(np.abs(x))):
        return fail
    bxa = b @ x @ a
    s = b @ x @ b
    if r_d > 0.0:
        if not r_d - s > 0.0:
            return fail
        den = r * r_d + s * (r_d - r)
        k = bxa * (r_d / den)
        k_d = bxa * (r / den)
        if _spectral_radius(a - np.outer(b, k) + np.outer(b, k_d)) >= 1.0:
            return fail
    else:
        k = bxa / (r + s)
    if _spectral_radius(a - np.outer(b, k)) >= 1.0:
        return fail
    return k


def gains(channels, q_rows, r: float, r_d: float | None) -> np.ndarray | None:
    """Gains of the three channels (3, n) or None when any channel is infeasible/unstable.

    Args:
        channels: three (A (n, n), b (n, 1)) discrete channel models.
        q_rows: three sequences of n diagonal weights.
        r: control weight.
        r_d: disturbance weight (> r) for the game, None for LQR/LQIR.
    """
    rows = []
    for (a, b), q in zip(channels, q_rows):
        k = channel_gain(np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(np.ravel(b), dtype=float),
                         np.asarray(q, dtype=float), float(r), 0.0 if r_d is None else float(r_d))
        if k.size == 0:
            return None
        rows.append(k)
    return np.array(rows)


__all__ = ["channel_gain", "gains"]
