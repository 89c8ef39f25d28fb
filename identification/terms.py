"""The twin's identifiable terms, their generic priors and the one anchored scale.

A term is a number of `twin.calibration.RigParameters` (the MJCF's own fields).  The fit works
in transformed coordinates z (log for a positive quantity, linear otherwise), with a Gaussian
prior per term in z centred on the MJCF's hand-set ("handbook") value: the prior is generic,
the same for every rig, and wide enough for another lab's build (inertia +-25 %, a thrust 4.5x
off, an exponent 2 +- 0.6, CG within centimetres).  Where the logs do not inform a term the
prior holds it; the fit reports which (`prior_share`).

The anchor.  Scaling every inertia and every torque (thrust, drag, gravity, friction) by one
factor leaves every attitude trajectory unchanged, so logs of attitude and commands fix only
ratios.  The pitch inertia about the pivot, Iyy, is anchored at the MJCF's value (Table 1,
0.03066 kg m^2): it is the one a lab measures most easily (a bifilar or compound pendulum
about the pitch hinge, the axis the frame swings on with roll and yaw locked), and any one
scale would do.  The other inertias (Ixx, Izz, Ixz), the rotor inertia and every torque term
are identified relative to it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from quad3dof.twin.calibration import FRAME_MASS_KG, RigParameters
from quad3dof.core.errors import InputError


@dataclasses.dataclass(frozen=True)
class Term:
    """One identifiable term.

    Attributes:
        name: its name (files, reports); unit: its unit.
        log: fitted as log(value) (a positive quantity) rather than the value.
        prior_sd: the prior's standard deviation in the fitted coordinate (log or value).
        low, high: bounds on the value.
        group: what it belongs to (inertia, thrust, drag, gravity, friction, damping, lag).
    """

    name: str
    unit: str
    log: bool
    prior_sd: float
    low: float
    high: float
    group: str

    def __post_init__(self) -> None:
        if not self.prior_sd > 0 or not self.low < self.high or (self.log and not self.low > 0):
            raise InputError(f"term {self.name}", "prior_sd > 0 and low < high (low > 0 on a log term)",
                             (self.prior_sd, self.low, self.high))

    def to_z(self, value):
        return np.log(value) if self.log else np.asarray(value, dtype=float)

    def from_z(self, z):
        return np.exp(z) if self.log else np.asarray(z, dtype=float)


#: rotor thrusts at W0 relative to their geometric mean: the prior's sd of each log-ratio (the rotors
#: of one build, motors, ESCs and propellers of one type, differ by 5-10 %)
ROTOR_SPREAD_SD = 0.08
#: the yaw drag arms of the two spin directions: the prior's sd of their log-ratio (a CW and a CCW
#: propeller of one design are mirror images: one drag-to-thrust ratio)
ARM_SPREAD_SD = 0.1

TERMS: tuple[Term, ...] = (
    Term("inertia_xx", "kg m^2", True, 0.25, 0.005, 0.2, "inertia"),
    Term("inertia_zz", "kg m^2", True, 0.25, 0.005, 0.3, "inertia"),
    Term("inertia_xz", "kg m^2", False, 0.0015, -0.02, 0.02, "inertia"),
    Term("rotor_inertia", "kg m^2", True, 0.5, 5e-6, 5e-4, "inertia"),
    *(Term(f"thrust_at_ref_{i}", "N", True, 1.5, 0.02, 20.0, "thrust") for i in range(1, 5)),
    Term("thrust_exponent", "-", False, 0.6, 1.4, 3.6, "thrust"),
    Term("yaw_drag_arm_ccw", "m", True, 1.0, 0.002, 1.0, "drag"),
    Term("yaw_drag_arm_cw", "m", True, 1.0, 0.002, 1.0, "drag"),
    Term("drag_exponent", "-", False, 0.5, 1.4, 3.6, "drag"),
    Term("cg_x", "m", False, 0.02, -0.06, 0.06, "gravity"),
    Term("cg_y", "m", False, 0.02, -0.06, 0.06, "gravity"),
    Term("cg_z", "m", False, 0.02, -0.06, 0.06, "gravity"),
    Term("pitch_ring_cg_z", "m", False, 0.01, -0.3, 0.3, "gravity"),
    Term("friction_roll", "N m", False, 0.02, 0.0, 0.3, "friction"),
    Term("friction_pitch", "N m", False, 0.02, 0.0, 0.3, "friction"),
    Term("friction_yaw", "N m", False, 0.02, 0.0, 0.3, "friction"),
    Term("damping_roll", "N m s", False, 0.1, 0.0, 1.0, "damping"),
    Term("damping_pitch", "N m s", False, 0.1, 0.0, 1.0, "damping"),
    Term("damping_yaw", "N m s", False, 0.2, 0.0, 2.0, "damping"),
    #: the rotors' and airframe's aerodynamic damping about the body axes (an 8-inch quadrotor's rotor
    #: damping is of the order of 0.01 N m s)
    *(Term(f"body_damping_{a}", "N m s", False, 0.05, 0.0, 1.0, "damping") for a in "xyz"),
    #: a motor's own lag (tens of ms); an ESC's start-up delay after motors-on is not one
    Term("motor_tau", "s", False, 0.05, 0.0, 0.15, "lag"),
)
NAMES = tuple(t.name for t in TERMS)
INDEX = {n: i for i, n in enumerate(NAMES)}
#: the anchored scale (see the module docstring)
ANCHOR = "inertia_yy"


def term(name: str) -> Term:
    if name not in INDEX:
        raise InputError("term", f"one of {', '.join(NAMES)}", name)
    return TERMS[INDEX[name]]


def to_vector(p: RigParameters) -> np.ndarray:
    """The terms' values of a parameter set, in TERMS order [each term's unit]."""
    ixx, _, izz, ixz = p.inertia_kgm2
    return np.array([ixx, izz, ixz, p.rotor_inertia_kgm2, *p.thrust_gain, p.thrust_exponent, *p.yaw_drag_arm_m,
                     p.drag_exponent, *p.cg_m, p.pitch_ring_cg_z_m, *p.friction_nm, *p.damping_nms, *p.body_damping_nms,
                     p.motor_tau_s], dtype=float)


def from_vector(x: Sequence[float] | np.ndarray, base: RigParameters) -> RigParameters:
    """A parameter set from term values in TERMS order; the anchor and the stops from base.

    Raises:
        InputError: the values are not a physical rig (field named by RigParameters).
    """
    v = [float(a) for a in x]
    if len(v) != len(TERMS):
        raise InputError("terms", f"{len(TERMS)} values in TERMS order", len(v))
    return dataclasses.replace(
        base, inertia_kgm2=(v[0], base.inertia_kgm2[1], v[1], v[2]), rotor_inertia_kgm2=v[3],
        thrust_gain=(v[4], v[5], v[6], v[7]), thrust_exponent=v[8], yaw_drag_arm_m=(v[9], v[10]),
        drag_exponent=v[11], cg_m=(v[12], v[13], v[14]), pitch_ring_cg_z_m=v[15], friction_nm=(v[16], v[17], v[18]),
        damping_nms=(v[19], v[20], v[21]), body_damping_nms=(v[22], v[23], v[24]), motor_tau_s=v[25])


def to_z(x: np.ndarray) -> np.ndarray:
    """Term values -> fitted coordinates."""
    return np.array([t.to_z(v) for t, v in zip(TERMS, x)], dtype=float)


def from_z(z: np.ndarray) -> np.ndarray:
    """Fitted coordinates -> term values."""
    return np.array([t.from_z(v) for t, v in zip(TERMS, z)], dtype=float)


def bounds_z() -> tuple[np.ndarray, np.ndarray]:
    return (np.array([t.to_z(t.low) if t.log else t.low for t in TERMS]),
            np.array([t.to_z(t.high) if t.log else t.high for t in TERMS]))


def clip(x: np.ndarray) -> np.ndarray:
    """Term values inside their bounds."""
    return np.clip(x, [t.low for t in TERMS], [t.high for t in TERMS])


def physical(x: np.ndarray, prior: Prior, steps: int = 30) -> np.ndarray:
    """Term values that make a physical rig: inside the bounds and, where the inertia (with the
    CG) is not a rigid body's, moved towards the prior mean until it is (`RigParameters`' check)."""
    x = clip(np.asarray(x, dtype=float))
    mean = np.asarray(prior.mean, dtype=float)
    for k in range(steps + 1):
        y = mean + (x - mean) * (1.0 - k / steps)
        try:
            from_vector(y, prior.base).apply_check()
            return y
        except InputError:
            continue
    return mean


@dataclasses.dataclass(frozen=True)
class Prior:
    """The generic prior: a mean per term (the handbook rig's values) and TERMS' sds, in the
    fitted coordinates.

    Attributes:
        base: the rig the terms are applied to (the handbook MJCF's values, the anchor among them).
        mean: prior mean per term [each term's unit].
    """

    base: RigParameters
    mean: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.mean) != len(TERMS) or not all(math.isfinite(v) for v in self.mean):
            raise InputError("prior.mean", f"{len(TERMS)} finite values", self.mean)

    @property
    def z(self) -> np.ndarray:
        return to_z(np.asarray(self.mean))

    @property
    def sd(self) -> np.ndarray:
        return np.array([t.prior_sd for t in TERMS])

    def residuals(self, z: np.ndarray) -> np.ndarray:
        """The prior's residuals at z: one per term, (z - mean) / sd; the rotors' spread (log thrust
        minus the rotors' mean log thrust) / ROTOR_SPREAD_SD; the drag arms' log-ratio / ARM_SPREAD_SD."""
        z = np.asarray(z)
        r = (z - self.z) / self.sd
        k = z[[INDEX[f"thrust_at_ref_{i}"] for i in range(1, 5)]]
        arms = (z[INDEX["yaw_drag_arm_ccw"]] - z[INDEX["yaw_drag_arm_cw"]]) / ARM_SPREAD_SD
        return np.concatenate([r, (k - k.mean()) / ROTOR_SPREAD_SD, [arms]])

    @classmethod
    def handbook(cls, base: RigParameters) -> Prior:
        """The prior centred on a rig's values (the MJCF's hand-set ones)."""
        return cls(base, tuple(float(v) for v in clip(to_vector(base))))


#: the MJCF's pitch ring mass [kg] (models/quad3dof.xml, body "pitch_ring")
PITCH_RING_MASS_KG = 0.1
#: the axes with a scale move (`scale_move`); pitch has none: its inertia is the anchor
SCALE_AXES = ("roll", "yaw")


def scale_move(x: np.ndarray, axis: str, factor: float) -> np.ndarray:
    """Term values (TERMS order) moved along an axis's scale: every term that sets that axis's
    acceleration per unit of torque times `factor`, the others compensated so the rest of the
    dynamics stays as it was.  Attitude data fix torque over inertia, and Iyy anchors pitch only:
    roll's and yaw's own scales are pinned by weak terms (gravity about roll, the couplings), so the
    fit's cost runs along a long, nearly flat valley there, which the refinement can stop in.

    - roll: Ixx, the roll pair's thrust (rotors 2 and 4), roll friction and damping (hinge and x_B), and the CG's
      y and z times factor (Ixz kept: it also sets yaw's response to roll torque); the pitch
      ring's CG keeps pitch's pendulum (m g cg_z + m_r g z_r), and the CW drag arm keeps the yaw
      torque of rotors 2 and 4.
    - yaw: Izz, both drag arms, yaw friction and damping (hinge and z_B) times factor (the rotors' spin-up
      reaction and the rings' yaw inertia are not scaled).
    """
    y = np.array(x, dtype=float)
    if axis == "roll":
        for name in ("inertia_xx", "thrust_at_ref_2", "thrust_at_ref_4", "friction_roll", "damping_roll",
                     "body_damping_x", "cg_y", "cg_z"):
            y[INDEX[name]] *= factor
        y[INDEX["pitch_ring_cg_z"]] -= FRAME_MASS_KG / PITCH_RING_MASS_KG * (y[INDEX["cg_z"]] - x[INDEX["cg_z"]])
        y[INDEX["yaw_drag_arm_cw"]] /= factor
    elif axis == "yaw":
        for name in ("inertia_zz", "yaw_drag_arm_ccw", "yaw_drag_arm_cw", "friction_yaw", "damping_yaw",
                     "body_damping_z"):
            y[INDEX[name]] *= factor
    else:
        raise InputError("axis", f"one of {', '.join(SCALE_AXES)}", axis)
    return y
