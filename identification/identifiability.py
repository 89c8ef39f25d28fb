"""What the logs cannot tell: the combinations of the twin's terms that the fitted windows do not
pin, each with the experiment that would pin it.

At the solution the least-squares Jacobian splits into the data's rows and the prior's rows. In
the prior's own units, the generalised eigenproblem (J_data' J_data) v = mu (J_prior' J_prior) v
gives the directions v the data inform and how much (mu: the data's information over the
prior's). A direction with mu below `WEAK_INFORMATION` that involves two or more terms is a
combination the logs leave to the prior (a single term is already reported by its interval's
prior share, `fit.Estimate`). A pair of terms whose posterior correlation passes
`STRONG_CORRELATION` is one the logs cannot separate, however well they pin each alone.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import scipy.linalg

#: the data's information along a direction over the prior's, below which the prior holds it [-]
WEAK_INFORMATION = 0.25
#: |posterior correlation| from which two terms are reported as not separated [-]
STRONG_CORRELATION = 0.9
#: a term takes part in a direction when its share of the unit vector (prior units) passes this [-]
MIN_SHARE = 0.3

#: the axes each term acts on, for the generic experiment
AXES_OF = {"inertia_xx": "roll", "inertia_zz": "yaw", "inertia_xz": "roll and yaw", "rotor_inertia": "roll and pitch",
           "thrust_at_ref_1": "pitch", "thrust_at_ref_3": "pitch", "thrust_at_ref_2": "roll", "thrust_at_ref_4": "roll",
           "yaw_drag_arm_ccw": "yaw", "yaw_drag_arm_cw": "yaw", "cg_x": "pitch", "cg_y": "roll",
           "cg_z": "roll and pitch", "pitch_ring_cg_z": "pitch", "friction_roll": "roll", "friction_pitch": "pitch",
           "friction_yaw": "yaw", "damping_roll": "roll", "damping_pitch": "pitch", "damping_yaw": "yaw",
           "body_damping_x": "roll", "body_damping_y": "pitch", "body_damping_z": "yaw"}


def experiment(terms: Sequence[str]) -> str:
    """The experiment that would pin a combination of these terms (the first rule that fits)."""
    s = set(terms)
    thrust = {t for t in s if t.startswith("thrust_at_ref_")}
    if thrust and s & {"cg_x", "cg_y"}:
        return ("step the mean speed of one rotor pair with its axis free (rotors 1 and 3 for pitch and cg_x, 2 and 4 "
                "for roll and cg_y): a CG offset's torque stays the same, a thrust imbalance's grows with the speed")
    if any(t.startswith("body_damping_") for t in s):
        return ("free roll, pitch and yaw together and turn the frame fast while it is tilted by 20 deg or more: "
                "level, a body axis is a hinge's and the two dampers are one; tilted, the body's damping couples "
                "the axes and a hinge's does not")
    for axis in ("roll", "pitch", "yaw"):
        if {f"friction_{axis}", f"damping_{axis}"} <= s:
            return (f"free {axis} and move it at two or more rates: Coulomb friction is the same at any rate, "
                    "damping grows with it")
    if s & {"yaw_drag_arm_ccw", "yaw_drag_arm_cw"} and s & {"inertia_zz", "inertia_xz", "friction_yaw", "damping_yaw"}:
        return ("free yaw alone and step the CCW pair (rotors 1, 3) against the CW pair (2, 4), at two sizes: the "
                "drag arm scales with the step, the inertia with the acceleration it gives")
    if "thrust_exponent" in s or "drag_exponent" in s:
        return "steps of the mean rotor speed over a wide range (hover -30 % to +30 %): the exponent bends the curve"
    if "motor_tau" in s:
        return "rotor-speed steps with an axis free, logged at 100 Hz or faster: the lag shows in the first 50 ms"
    if {"cg_z", "pitch_ring_cg_z"} <= s:
        return "free roll alone beside pitch alone: only the frame's CG height acts on roll, both on pitch"
    axes = sorted({a for t in s for a in AXES_OF.get(t, "roll and pitch and yaw").split(" and ")},
                  key=("roll", "pitch", "yaw").index)
    return f"free {' and '.join(axes)} one axis at a time, with rotor steps of two sizes"


@dataclasses.dataclass(frozen=True)
class Unpinned:
    """A combination of terms the logs do not pin.

    Attributes:
        terms: its terms, largest share first, with their weights: the direction as each term's change
            over its prior's marginal sd, normalised (exact prior units where the prior is diagonal;
            the rotors-alike and drag-arm spreads couple a few terms).
        information: the data's information along it over the prior's (< WEAK_INFORMATION), or None
            for a strongly correlated pair.
        correlation: a pair's posterior correlation, or None for a direction.
        experiment: the experiment that would pin it.
    """

    terms: tuple[tuple[str, float], ...]
    information: float | None
    correlation: float | None
    experiment: str

    def text(self) -> str:
        """One line: what is not pinned, and how to pin it."""
        if self.correlation is not None:
            what = f"{self.terms[0][0]} against {self.terms[1][0]} (correlation {self.correlation:+.2f})"
        else:
            first, *rest = self.terms
            what = f"{first[1]:.2f} {first[0]}" + "".join(f" {'-' if w < 0 else '+'} {abs(w):.2f} {n}" for n, w in rest)
            what += f" in prior units (the logs' information {self.information:.2f} of the prior's)"
        return f"{what}: {self.experiment}"


def unpinned(jac: np.ndarray, n_data: int, names: Sequence[str]) -> tuple[Unpinned, ...]:
    """The combinations of the terms `names` that the data rows (the first n_data) of the
    least-squares Jacobian `jac` (rows: data then prior; columns: names) leave to the prior or
    cannot separate (see the module docstring)."""
    jd, jp = jac[:n_data], jac[n_data:]
    info_d, info_p = jd.T @ jd, jp.T @ jp
    mu, vecs = scipy.linalg.eigh(info_d, info_p + 1e-12 * np.trace(info_p) * np.eye(len(names)))
    prior_sd = np.sqrt(np.clip(np.diag(np.linalg.inv(info_p)), 0.0, None))
    out: list[Unpinned] = []
    for m, v in zip(mu, vecs.T):
        if m >= WEAK_INFORMATION:
            continue
        u = v / prior_sd  # in prior units: each term's change over its prior sd
        u = u / np.linalg.norm(u)
        big = [k for k in np.argsort(-np.abs(u)) if abs(u[k]) >= MIN_SHARE]
        if len(big) >= 2:
            sign = np.sign(u[big[0]])
            out.append(Unpinned(tuple((names[k], float(sign * u[k])) for k in big), float(max(m, 0.0)), None,
                                experiment([names[k] for k in big])))
    cov = np.linalg.pinv(jac.T @ jac, rcond=1e-12)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.nan_to_num(cov / np.outer(sd, sd))
    seen = [{n for n, _ in u.terms} for u in out]
    for i, j in zip(*(idx.tolist() for idx in np.triu_indices(len(names), 1))):
        pair = {names[i], names[j]}
        if abs(corr[i, j]) >= STRONG_CORRELATION and not any(pair <= s for s in seen):
            out.append(Unpinned(((names[i], 1.0), (names[j], float(np.sign(corr[i, j])))), None, float(corr[i, j]),
                                experiment([names[i], names[j]])))
    return tuple(out)
