"""The authors' own LQIR-DG computation, so that rig runs can be replayed with their gains.

Their eq. (26)-(27) and code carry a plus sign on both coupling terms: the open-loop Nash
game in which the disturbance player also minimizes the state cost, not the zero-sum
game of `control.game`.  They integrate the coupled Riccati differential equations

    -P'   = A'P + P A + Q - P S P - P S_d P_d
    -P_d' = A'P_d + P_d A + Q - P_d S_d P_d - P_d S P

backward over t_f = 15 s from P(t_f) = P_d(t_f) = 10 I on the 4-state augmentation
(e, e_dot, int e, int e_dot), S = B R^-1 B', S_d = B R_d^-1 B', and use P(0) as constant
gains: u = K x with K = R^-1 B' P(0), d = K_d x with K_d = R_d^-1 B' P_d(0) (rig-data
manifest, `weights_note`).  Gains are on (e, e_dot, int e, int e_dot) with e = ref - angle.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quad3dof.control.linalg import matrix, positive, weight

AUTHORS_HORIZON_S = 15.0  # rig-data manifest weights_note
AUTHORS_TERMINAL = 10.0  # P(t_f) = 10 I


@dataclasses.dataclass(frozen=True)
class AuthorsDesign:
    """Attributes:
        K: (1, 4) control gains on (e, e_dot, int e, int e_dot).
        K_d: (1, 4) disturbance gains.
        P: (4, 4) P(0).
    """

    K: np.ndarray
    K_d: np.ndarray
    P: np.ndarray


def double_integrator_4state(pendulum: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A (4, 4), B (4, 1) on (e, e_dot, int e, int e_dot); e'' = -a + pendulum * e."""
    a = np.array([[0.0, 1.0, 0, 0], [pendulum, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0]])
    b = np.array([[0.0], [1.0], [0.0], [0.0]])
    return a, b


def nash_rde(a, b, q, r: float, r_d: float, horizon_s: float = AUTHORS_HORIZON_S,
             terminal: float = AUTHORS_TERMINAL) -> AuthorsDesign:
    """Integrate the authors' coupled Riccati differential equations backward to t = 0."""
    a = matrix(a, (4, 4), "A")
    b = matrix(np.asarray(b, dtype=float).reshape(4, 1), (4, 1), "B")
    q = weight(q, 4, "Q")
    r, r_d = positive(r, "R"), positive(r_d, "R_d")
    s, s_d = b @ b.T / r, b @ b.T / r_d

    def rhs(t, x):  # in reversed time tau = t_f - t: dP/dtau = A'P + PA + Q - ...
        p, pd = x[:16].reshape(4, 4), x[16:].reshape(4, 4)
        dp = a.T @ p + p @ a + q - p @ s @ p - p @ s_d @ pd
        dpd = a.T @ pd + pd @ a + q - pd @ s_d @ pd - pd @ s @ p
        return np.concatenate([dp.ravel(), dpd.ravel()])

    from scipy.integrate import solve_ivp  # this design's own dependency, not every run's

    x0 = np.concatenate([np.eye(4).ravel(), np.eye(4).ravel()]) * terminal
    sol = solve_ivp(rhs, (0.0, positive(horizon_s, "horizon_s")), x0, method="LSODA", rtol=1e-10, atol=1e-10)
    if not sol.success:
        raise ValueError(f"authors' Riccati ODE failed: {sol.message}")
    p, pd = sol.y[:16, -1].reshape(4, 4), sol.y[16:, -1].reshape(4, 4)
    return AuthorsDesign(K=(b.T @ p) / r, K_d=(b.T @ pd) / r_d, P=p)


def to_state_feedback(k4: np.ndarray) -> np.ndarray:
    """Authors' gains on (e, e_dot, int e, int e_dot) as this project's row on
    (rate, angle - ref, int(angle - ref), int(rate)): e = -(angle - ref), e_dot = -rate,
    and u = +K x_a becomes acc = -K' x."""
    k = np.asarray(k4, dtype=float).ravel()
    return np.array([k[1], k[0], k[2], k[3]])
