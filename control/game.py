"""LQIR-DG: the zero-sum linear quadratic game with integral action (paper eq. 21-25).

The controller u (weight R) plays against an input disturbance d (weight R_d):

    A'P + P A + Q - P (B R^-1 B' - B_d R_d^-1 B_d') P = 0,
    u = -K x, K = R^-1 B' P,   d_worst = K_d x, K_d = R_d^-1 B_d' P.

The Riccati equation is solved as a generalized ARE with the stacked input [B, B_d] and
the indefinite weight diag(R, -R_d) (scipy's solvers); for the sampled loop the discrete
game Riccati equation is solved the same way.  With B_d = B (the paper's case) the game
equals an LQR with R_eff = (R^-1 - R_d^-1)^-1 and K = R^-1 R_eff K_lqr(Q, R_eff): the
tests use that identity as the oracle, this module does not.

Refused, with a message naming the failing condition: R_d <= R when B_d = B (no saddle
point), a Riccati solution that is not positive semi-definite or not stabilizing, a
sampled game whose maximizer is not concave (R_d - B_d' P B_d <= 0), and the paper's
literal 4-state augmentation (angle, rate, integral(angle), integral(rate)), which is not
stabilizable.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from quad3dof.control.linalg import controllability_defect, matrix, weight

FOUR_STATE_NAMES = ("angle", "rate", "integral(angle)", "integral(rate)")


class InfeasibleGame(ValueError):
    """The game has no saddle point for these weights (or this model)."""


@dataclasses.dataclass(frozen=True)
class GameDesign:
    """A solved game.

    Attributes:
        K: control gain (m, n); u = -K x.
        K_d: worst-case disturbance gain (m_d, n); d = K_d x.
        P: the Riccati solution (n, n), positive semi-definite.
        poles: eigenvalues of the loop under u alone, A - B K (continuous: s-plane,
            discrete: z-plane).
        saddle_margin: the smallest eigenvalue of the saddle-point condition: R_d - R for
            B_d = B in continuous time (general: the closed loop A - B K + B_d K_d must be
            stable and P >= 0), R_d - B_d' P B_d for the sampled game; > 0 when it holds.
        discrete: True for the sampled-loop design.
    """

    K: np.ndarray
    K_d: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    saddle_margin: float
    discrete: bool

    @property
    def spectral_radius(self) -> float:
        """max |eig| of the loop under u (discrete designs)."""
        return float(np.max(np.abs(self.poles)))


def _check(a, b, q, r, r_d, b_d):
    a = np.atleast_2d(np.asarray(a, dtype=float))
    n = a.shape[0]
    a = matrix(a, (n, n), "A")
    b = np.asarray(b, dtype=float).reshape(n, -1)
    b = matrix(b, (n, b.shape[1]), "B")
    if b_d is None:
        b_d = b
    else:
        b_d = np.asarray(b_d, dtype=float).reshape(n, -1)
        b_d = matrix(b_d, (n, b_d.shape[1]), "B_d")
    m, md = b.shape[1], b_d.shape[1]
    q = weight(q, n, "Q")
    r = weight(r, m, "R", definite=True)
    r_d = weight(r_d, md, "R_d", definite=True)
    rank, direction = controllability_defect(a, b)
    if rank < n:
        names = FOUR_STATE_NAMES if n == 4 else tuple(f"x{i}" for i in range(n))
        terms = " ".join(f"{c:+.3g} {names[i]}" for i, c in enumerate(direction) if abs(c) > 1e-9)
        raise InfeasibleGame(f"the model is not stabilizable: controllability rank {rank} of {n}; "
                             f"the direction {terms} cannot be steered (for the paper's 4-state augmentation, "
                             "integral(rate) and the angle obey the same equation: use the 3-state "
                             "(rate, angle, integral(angle)))")
    same_input = b_d.shape == b.shape and np.allclose(b_d, b)
    if same_input:
        margin = np.linalg.eigvalsh(r_d - r).min()
        if not margin > 0:
            raise InfeasibleGame(f"R_d must exceed R when the disturbance enters through the input (B_d = B): "
                                 f"R_d = {np.diag(r_d).tolist()}, R = {np.diag(r).tolist()} (no saddle point)")
    return a, b, b_d, q, r, r_d, same_input


def _finish(a, b, b_d, r, r_d, p, discrete: bool, same_input: bool) -> GameDesign:
    p = (p + p.T) / 2
    eig = np.linalg.eigvalsh(p)
    if eig.min() < -1e-9 * max(1.0, abs(eig).max()):
        raise InfeasibleGame(f"the game Riccati solution is not positive semi-definite "
                             f"(smallest eigenvalue {eig.min():.3g}): no saddle point for these weights")
    if discrete:
        bb = np.hstack([b, b_d])
        lam = scipy.linalg.block_diag(r, -r_d)
        gains = np.linalg.solve(lam + bb.T @ p @ bb, bb.T @ p @ a)
        k, k_d = gains[: b.shape[1]], -gains[b.shape[1]:]
        margin = float(np.linalg.eigvalsh(r_d - b_d.T @ p @ b_d).min())
        if not margin > 0:
            raise InfeasibleGame(f"sampled game: R_d - B_d' P B_d = {margin:.3g} <= 0, the disturbance's problem "
                                 "is not concave (no saddle point at this rate)")
        worst = a - b @ k + b_d @ k_d
        if np.max(np.abs(np.linalg.eigvals(worst))) >= 1:
            raise InfeasibleGame("sampled game: the loop under the worst-case disturbance is unstable")
        poles = np.linalg.eigvals(a - b @ k)
    else:
        k = np.linalg.solve(r, b.T @ p)
        k_d = np.linalg.solve(r_d, b_d.T @ p)
        worst = a - b @ k + b_d @ k_d
        if np.max(np.linalg.eigvals(worst).real) >= 0:
            raise InfeasibleGame("the loop under the worst-case disturbance is not stable: no saddle point")
        margin = (float(np.linalg.eigvalsh(r_d - r).min()) if same_input
                  else float(-np.max(np.linalg.eigvals(worst).real)))
        poles = np.linalg.eigvals(a - b @ k)
    return GameDesign(K=k, K_d=k_d, P=p, poles=poles, saddle_margin=margin, discrete=discrete)


def lqir_dg(a, b, q, r, r_d, b_d=None) -> GameDesign:
    """Continuous zero-sum game design (paper eq. 21-25, the sign of conventions.md).

    Args:
        a: (n, n) augmented state matrix.
        b: (n, m) control input matrix.
        q: state weight (n weights or (n, n)).
        r: control weight (m weights or (m, m)).
        r_d: disturbance weight (m_d weights or (m_d, m_d)).
        b_d: (n, m_d) disturbance input; None means B_d = B (the paper's input disturbance).

    Raises:
        InfeasibleGame: R_d <= R (B_d = B), P not PSD, not stabilizable, no stable saddle.
    """
    return _solve(a, b, q, r, r_d, b_d, discrete=False)


def dlqir_dg(a, b, q, r, r_d, b_d=None) -> GameDesign:
    """Sampled-loop zero-sum game design: the discrete game Riccati equation.

    x[k+1] = A x + B u + B_d d, cost sum x'Qx + u'Ru - d'R_d d; arguments as `lqir_dg`
    with the discrete (A, B, B_d).
    """
    return _solve(a, b, q, r, r_d, b_d, discrete=True)


def _solve(a, b, q, r, r_d, b_d, discrete: bool) -> GameDesign:
    """Both games: the ARE with stacked inputs [B, B_d] and weight diag(R, -R_d)."""
    a, b, b_d, q, r, r_d, same = _check(a, b, q, r, r_d, b_d)
    bb = np.hstack([b, b_d])
    lam = scipy.linalg.block_diag(r, -r_d)
    solver = scipy.linalg.solve_discrete_are if discrete else scipy.linalg.solve_continuous_are
    try:
        p = solver(a, bb, q, lam)
    except (np.linalg.LinAlgError, ValueError) as exc:
        kind = "sampled game" if discrete else "game"
        raise InfeasibleGame(f"the {kind} Riccati equation has no stabilizing solution ({exc})") from None
    try:
        return _finish(a, b, b_d, r, r_d, p, discrete, same)
    except np.linalg.LinAlgError as exc:  # R_d within rounding of R: the gains' system is singular
        raise InfeasibleGame(f"the game is numerically singular ({exc}): R_d too close to R, no usable saddle "
                             "point") from None


def four_state_augmentation(channel_a, channel_b) -> tuple[np.ndarray, np.ndarray]:
    """The paper's literal eq. (20) for one channel, state (angle, rate, int angle, int rate).

    Provided so that it can be refused with a reason; it is not stabilizable.
    """
    a2 = np.asarray(channel_a, dtype=float)  # (rate, angle) order
    b2 = np.asarray(channel_b, dtype=float).reshape(2, 1)
    perm = [1, 0]  # to (angle, rate)
    a = np.zeros((4, 4))
    a[:2, :2] = a2[np.ix_(perm, perm)]
    a[2:, :2] = np.eye(2)
    b = np.zeros((4, 1))
    b[:2] = b2[perm]
    return a, b


def riccati_residual(a, b, q, r, r_d, p, b_d=None) -> float:
    """max |A'P + PA + Q - P (B R^-1 B' - B_d R_d^-1 B_d') P| (continuous)."""
    b_d = b if b_d is None else b_d
    r = np.atleast_2d(r)
    r_d = np.atleast_2d(r_d)
    s = b @ np.linalg.solve(r, b.T) - b_d @ np.linalg.solve(r_d, b_d.T)
    return float(np.abs(a.T @ p + p @ a + np.atleast_2d(q) - p @ s @ p).max())


__all__ = ["GameDesign", "InfeasibleGame", "dlqir_dg", "four_state_augmentation", "lqir_dg", "riccati_residual"]
