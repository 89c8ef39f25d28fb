"""The rig's identifiable parameters, and their place in the MJCF (applied to an MjSpec).

Every parameter is a physical term of the model, written where the MJCF keeps it:

- actuators: the thrust of rotor i on its commanded speed W_i [rad/s] is
  k_i (W_i / W0)^n (`<general gainprm>` of `thrust<i>` holds k_i, the thrust at W0 [N]; the
  numerics `thrust_exponent` and `thrust_ref_speed_rad_s` hold n and W0; the loop sends
  ctrl = (Omega / W0)^n of its lagged speed, `twin.rotors`; the lag `motor_tau_s` sets the spin
  servos); rotor i's yaw drag torque is a_i k_i (W_i / W0)^n_d (`<general gainprm>` of `drag<i>`
  holds a_i k_i, the drag torque at W0 [N m]; the numeric `drag_exponent` holds n_d), with the
  drag arm a [m] (drag torque per N of thrust at W0) one value per spin direction (CCW rotors 1,
  3; CW rotors 2, 4);
- mass properties: the inertia of the frame with its rotors about the pivot (Ixx, Iyy, Izz and
  the product Ixz; the MJCF holds the frame's inertia about its CG and each rotor disc's own),
  the rotor's spin inertia, the frame's CG as a 3-vector in the body frame (x forward, y right,
  z down: a negative z is above the pivot), the pitch ring's CG height (its gravity term);
- the gimbal: Coulomb (`frictionloss`) and viscous (`damping`) friction per axis, and the
  stops (joint ranges) at the measured angles.

Attitude data fix torques over inertia only: scaling every inertia and every torque by one
factor leaves every trajectory unchanged, so identification anchors one scale (the pitch
inertia Iyy, `identification.terms`).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from quad3dof.core import tomlfile
from quad3dof.core.errors import InputError, UnknownKey
from quad3dof.twin.variants import AXES

#: rotors turning counter-clockwise seen from above (conventions.md): 1 and 3
CCW_ROTORS = (0, 2)
#: the frame's mass in the MJCF (body "quad", Table 1) [kg]: `apply_check` tests without a spec
FRAME_MASS_KG = 1.074
#: MuJoCo's own test of a body's principal inertia (A + B >= C), with a margin [-]
TRIANGLE_MARGIN = 1e-9


def pivot_tensor(inertia: tuple[float, float, float, float]) -> np.ndarray:
    """The (3, 3) tensor of (Ixx, Iyy, Izz, Ixz) [kg m^2] in body axes (its xz entry is -Ixz)."""
    ixx, iyy, izz, ixz = inertia
    return np.array([[ixx, 0.0, -ixz], [0.0, iyy, 0.0], [-ixz, 0.0, izz]])


def physical_inertia(tensor: np.ndarray) -> bool:
    """A rigid body's inertia tensor: positive definite, and its principal moments satisfy the
    triangle inequality A + B >= C (what MuJoCo's compiler checks)."""
    w = np.linalg.eigvalsh(0.5 * (tensor + tensor.T))
    return bool(w[0] > 0 and w[0] + w[1] >= w[2] * (1.0 + TRIANGLE_MARGIN))


def _rotor_discs(spec: mujoco.MjSpec) -> np.ndarray:
    """The four rotor discs' inertia about the pivot in body axes [kg m^2] (each disc's own,
    diag(I/2, I/2, I), plus its tiny mass at its position)."""
    out = np.zeros((3, 3))
    for i in range(1, 5):
        body = spec.body(f"rotor{i}")
        m = float(body.mass)
        pos = np.asarray(body.pos, dtype=float)
        out += np.diag(np.asarray(body.inertia, dtype=float)) + m * (float(pos @ pos) * np.eye(3) - np.outer(pos, pos))
    return out


def _finite(name: str, values, n: int, low: float | None = None, high: float | None = None) -> tuple[float, ...]:
    vals = tuple(float(v) for v in values)
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputError(name, f"{n} finite numbers", values)
    for v in vals:
        if (low is not None and v < low) or (high is not None and v > high):
            raise InputError(name, f"values in [{low}, {high}]", values)
    return vals


@dataclasses.dataclass(frozen=True)
class RigParameters:
    """The identifiable parameters of the rig model (SI units).

    Attributes:
        inertia_kgm2: the frame with its rotors about the pivot, (Ixx, Iyy, Izz, Ixz) in body axes
            [kg m^2] (tensor entry xz = -Ixz); it must be a physical inertia (`physical_inertia`).
        rotor_inertia_kgm2: one rotor's spin inertia I_r [kg m^2] (gyroscopic and spin-up torques).
        thrust_gain: k_i per rotor, the thrust at the reference speed W0: thrust = k_i (W_i / W0)^n
            [N], (4,).
        thrust_exponent: n [-] (2: the paper's b Omega^2).
        yaw_drag_arm_m: yaw drag torque per N of thrust at W0 [m], (CCW rotors 1 and 3, CW rotors 2 and 4).
        drag_exponent: n_d of the drag torque on the commanded speed [-] (2: the paper's d Omega^2).
        cg_m: the frame's CG in the body frame (x forward, y right, z down) [m], (3,).
        pitch_ring_cg_z_m: the pitch ring's CG along its z axis (down) [m].
        friction_nm: Coulomb friction (roll, pitch, yaw) [N m].
        damping_nms: viscous friction (roll, pitch, yaw) [N m s/rad].
        motor_tau_s: first-order lag of the rotor speed [s] (0: none).
        stops_deg: (low, high) stop of roll and of pitch [deg].
        body_damping_nms: damping of the body rates about x_B, y_B, z_B [N m s/rad] (the MJCF's
            body dampers: the rotors' and airframe's aerodynamic damping, about the body axes
            rather than the hinges).
    """

    inertia_kgm2: tuple[float, float, float, float]
    rotor_inertia_kgm2: float
    thrust_gain: tuple[float, float, float, float]
    thrust_exponent: float
    yaw_drag_arm_m: tuple[float, float]
    drag_exponent: float
    cg_m: tuple[float, float, float]
    pitch_ring_cg_z_m: float
    friction_nm: tuple[float, float, float]
    damping_nms: tuple[float, float, float]
    motor_tau_s: float
    stops_deg: tuple[tuple[float, float], tuple[float, float]]
    body_damping_nms: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia_kgm2", _finite("inertia_kgm2", self.inertia_kgm2, 4, -10.0, 10.0))
        if not physical_inertia(pivot_tensor(self.inertia_kgm2)):
            raise InputError("inertia_kgm2", "a rigid body's inertia (Ixx, Iyy, Izz, Ixz): positive definite, "
                             "each principal moment at most the sum of the other two", self.inertia_kgm2)
        if not (math.isfinite(self.rotor_inertia_kgm2) and 0 < self.rotor_inertia_kgm2 < 0.01):
            raise InputError("rotor_inertia_kgm2", "a spin inertia in (0, 0.01) kg m^2", self.rotor_inertia_kgm2)
        object.__setattr__(self, "thrust_gain", _finite("thrust_gain", self.thrust_gain, 4, 0.0))
        if not self.thrust_exponent > 0 or not math.isfinite(self.thrust_exponent):
            raise InputError("thrust_exponent", "a finite exponent > 0", self.thrust_exponent)
        if not all(k > 0 for k in self.thrust_gain):
            raise InputError("thrust_gain", "4 gains > 0", self.thrust_gain)
        object.__setattr__(self, "yaw_drag_arm_m", _finite("yaw_drag_arm_m", self.yaw_drag_arm_m, 2, 0.0, 1.0))
        if not all(a > 0 for a in self.yaw_drag_arm_m):
            raise InputError("yaw_drag_arm_m", "2 arms > 0 [m] (every rotor's drag reacts on the frame)",
                             self.yaw_drag_arm_m)
        if not (math.isfinite(self.drag_exponent) and 0 < self.drag_exponent <= 6):
            raise InputError("drag_exponent", "a finite exponent in (0, 6]", self.drag_exponent)
        object.__setattr__(self, "cg_m", _finite("cg_m", self.cg_m, 3, -0.2, 0.2))
        if not (math.isfinite(self.pitch_ring_cg_z_m) and abs(self.pitch_ring_cg_z_m) <= 1.0):
            raise InputError("pitch_ring_cg_z_m", "a height within +-1 m", self.pitch_ring_cg_z_m)
        object.__setattr__(self, "friction_nm", _finite("friction_nm", self.friction_nm, 3, 0.0))
        object.__setattr__(self, "damping_nms", _finite("damping_nms", self.damping_nms, 3, 0.0))
        object.__setattr__(self, "body_damping_nms", _finite("body_damping_nms", self.body_damping_nms, 3, 0.0))
        if not (math.isfinite(self.motor_tau_s) and 0 <= self.motor_tau_s <= 5.0):
            raise InputError("motor_tau_s", "a time constant in [0, 5] s", self.motor_tau_s)
        stops = tuple(_finite(f"stops_deg[{i}]", s, 2, -90.0, 90.0) for i, s in enumerate(self.stops_deg))
        if len(stops) != 2 or not all(lo < 0 < hi for lo, hi in stops):
            raise InputError("stops_deg", "(low < 0 < high) for roll and for pitch [deg]", self.stops_deg)
        object.__setattr__(self, "stops_deg", stops)

    @classmethod
    def of_spec(cls, spec: mujoco.MjSpec) -> RigParameters:  # noqa: D417
        """The parameters a spec holds now (the inverse of `apply`)."""
        gains: list[float] = []
        arms: tuple[list[float], list[float]] = ([], [])
        for i in range(4):
            gains.append(float(spec.actuator(f"thrust{i + 1}").gainprm[0]))
            arms[0 if i in CCW_ROTORS else 1].append(float(spec.actuator(f"drag{i + 1}").gainprm[0]) / gains[-1])
        quad = spec.body("quad")
        roll, pitch, yaw = (spec.joint(a) for a in AXES)
        cx, cy, cz = (float(v) for v in quad.ipos)

        def stop(j) -> tuple[float, float]:
            return math.degrees(float(j.range[0])), math.degrees(float(j.range[1]))

        body = [-float(spec.actuator(f"body_damping_{a}").biasprm[2]) for a in "xyz"]
        c = np.array([cx, cy, cz])
        full = np.asarray(quad.fullinertia, dtype=float)  # ixx iyy izz ixy ixz iyz about the CG
        tensor = np.array([[full[0], full[3], full[4]], [full[3], full[1], full[5]], [full[4], full[5], full[2]]])
        pivot = tensor + float(quad.mass) * (float(c @ c) * np.eye(3) - np.outer(c, c)) + _rotor_discs(spec)
        return cls(inertia_kgm2=(float(pivot[0, 0]), float(pivot[1, 1]), float(pivot[2, 2]), float(-pivot[0, 2])),
                   rotor_inertia_kgm2=float(spec.body("rotor1").inertia[2]),
                   thrust_gain=(gains[0], gains[1], gains[2], gains[3]),
                   thrust_exponent=float(spec.numeric("thrust_exponent").data[0]),
                   yaw_drag_arm_m=(float(np.mean(arms[0])), float(np.mean(arms[1]))),
                   drag_exponent=float(spec.numeric("drag_exponent").data[0]), cg_m=(cx, cy, cz),
                   pitch_ring_cg_z_m=float(spec.body("pitch_ring").ipos[2]),
                   friction_nm=(float(roll.frictionloss), float(pitch.frictionloss), float(yaw.frictionloss)),
                   damping_nms=(float(roll.damping[0]), float(pitch.damping[0]), float(yaw.damping[0])),
                   motor_tau_s=float(spec.numeric("motor_tau_s").data[0]), stops_deg=(stop(roll), stop(pitch)),
                   body_damping_nms=(body[0], body[1], body[2]))

    def apply_check(self) -> None:
        """Raise InputError when `apply` would (the frame left with no physical inertia about its
        CG), without a spec: the MJCF's frame mass, rotor positions and their tiny mass."""
        discs = np.diag([2.0, 2.0, 4.0]) * self.rotor_inertia_kgm2
        c = np.asarray(self.cg_m, dtype=float)
        tensor = pivot_tensor(self.inertia_kgm2) - discs - FRAME_MASS_KG * (float(c @ c) * np.eye(3) - np.outer(c, c))
        if not physical_inertia(tensor):
            raise InputError("inertia_kgm2", f"an inertia that leaves the frame a physical one about its CG "
                             f"{tuple(round(v, 4) for v in self.cg_m)} m", self.inertia_kgm2)

    def apply(self, spec: mujoco.MjSpec) -> None:
        """Write the parameters into a spec (in place): the rotor discs' inertia, then the
        frame's inertia about its CG such that the frame with its rotors has `inertia_kgm2` about
        the pivot (parallel axes).

        Raises:
            InputError: the inertia left for the frame about its CG is not a physical one (field
                "inertia_kgm2": a CG too far from the pivot for that inertia).
        """
        spec.numeric("thrust_exponent").data = [self.thrust_exponent]
        spec.numeric("drag_exponent").data = [self.drag_exponent]
        ir = self.rotor_inertia_kgm2
        for i in range(1, 5):
            spec.body(f"rotor{i}").inertia = [0.5 * ir, 0.5 * ir, ir]
        for i in range(4):
            spec.actuator(f"thrust{i + 1}").gainprm[0] = self.thrust_gain[i]
            spec.actuator(f"drag{i + 1}").gainprm[0] = self.yaw_drag_arm_m[0 if i in CCW_ROTORS else 1] \
                * self.thrust_gain[i]
        quad = spec.body("quad")
        new = np.asarray(self.cg_m, dtype=float)
        m = float(quad.mass)
        tensor = pivot_tensor(self.inertia_kgm2) - _rotor_discs(spec) - m * (float(new @ new) * np.eye(3)
                                                                            - np.outer(new, new))
        if not physical_inertia(tensor):
            raise InputError("inertia_kgm2", f"an inertia that leaves the frame a physical one about its CG "
                             f"{tuple(round(v, 4) for v in self.cg_m)} m", self.inertia_kgm2)
        quad.fullinertia = [tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]]
        quad.ipos = list(new)
        ring = spec.body("pitch_ring")
        ring.ipos = [0.0, 0.0, self.pitch_ring_cg_z_m]
        for i, a in enumerate(AXES):
            j = spec.joint(a)
            if j is None:  # a locked axis (deleted joint) has no friction
                continue
            j.frictionloss = self.friction_nm[i]
            j.damping = [self.damping_nms[i], 0.0, 0.0]
        for a, c in zip("xyz", self.body_damping_nms):
            spec.actuator(f"body_damping_{a}").biasprm[2] = -c
        for a, (lo, hi) in zip(("roll", "pitch"), self.stops_deg):
            if spec.joint(a) is not None:
                spec.joint(a).range = [math.radians(lo), math.radians(hi)]
        set_motor_tau(spec, self.motor_tau_s)


#: the servo's gain is capped where e^(-h / tau) is 0 to double precision: a lag this far below one
#: physics step is no lag (and e^(h / tau) would overflow)
MAX_STEPS_PER_TAU = 40.0


def set_timestep(spec: mujoco.MjSpec, timestep_s: float) -> None:
    """Set the physics step and the spin servos' gain that the lag (the spec's `motor_tau_s`)
    needs at that step (`set_motor_tau`)."""
    spec.option.timestep = timestep_s
    set_motor_tau(spec, float(spec.numeric("motor_tau_s").data[0]))


def set_motor_tau(spec: mujoco.MjSpec, tau_s: float) -> None:
    """Set the first-order lag of the rotor speed: the numeric and the spin servos' gain
    kv = I_r (e^(h / tau) - 1) / h at the spec's physics step h, which makes MuJoCo's implicit
    servo the exact lag e^(-h / tau) per step (`twin.rotors`).  Call it after the step is set.

    tau_s = 0 removes the lag: the speed is the command, and the spin servo gets the time
    constant of one physics step.
    """
    spec.numeric("motor_tau_s").data = [tau_s]
    inertia = float(spec.body("rotor1").inertia[2])
    h = spec.option.timestep
    spin_tau = tau_s if tau_s > 0 else h
    for i in range(1, 5):
        spin = spec.actuator(f"spin{i}")
        kv = inertia * math.expm1(min(h / spin_tau, MAX_STEPS_PER_TAU)) / h
        spin.gainprm[0] = kv
        spin.biasprm[2] = -kv


@dataclasses.dataclass(frozen=True)
class Calibration:
    """An identified rig: its parameters, the physics step they were identified at, and where
    they came from.

    Attributes:
        parameters: the MJCF terms.
        timestep_s: the physics step the twin runs at [s].
        source: the file.
    """

    parameters: RigParameters
    timestep_s: float
    source: str

    def apply(self, spec: mujoco.MjSpec) -> None:
        """The physics step, the parameters, and the mixer's b and d set to the thrust and drag
        curves' slopes at the mixer's hover speed (`omega_mean_rpm`), so that the controllers' model
        of the rotors is the identified one: b = (n / 2) k W_h^(n - 2) / W0^n with k the rotors' mean
        thrust at W0, d = (n_d / 2) q W_h^(n_d - 2) / W0^n_d with q their mean drag torque at W0.
        The mixer of eq. (5-8) has one b for
        every rotor: with the fitted rotors 1.36x apart, a roll torque command gives 0.90x and a
        pitch one 1.10x its torque on this rig, and a yaw command leaks into roll and pitch."""
        spec.option.timestep = self.timestep_s  # first: the spin servos' gain follows the step
        self.parameters.apply(spec)
        p = self.parameters
        w0 = float(spec.numeric("thrust_ref_speed_rad_s").data[0])
        w_h = float(spec.numeric("omega_mean_rpm").data[0]) * math.pi / 30.0
        k = float(np.mean(p.thrust_gain))
        b = 0.5 * p.thrust_exponent * k * w_h ** (p.thrust_exponent - 2.0) / w0 ** p.thrust_exponent
        q = float(np.mean(p.thrust_gain) * np.mean(p.yaw_drag_arm_m))
        d = 0.5 * p.drag_exponent * q * w_h ** (p.drag_exponent - 2.0) / w0 ** p.drag_exponent
        spec.numeric("thrust_factor_b").data = [b]
        spec.numeric("drag_factor_d").data = [d]


RIG_KEYS = {"inertia_kgm2", "rotor_inertia_kgm2", "thrust_gain", "thrust_exponent", "yaw_drag_arm_m",
            "drag_exponent", "cg_m", "pitch_ring_cg_z_m", "friction_nm",
            "damping_nms", "motor_tau_s", "stops_deg"}
#: the [rig] keys a file may leave out (a file written before the term: its default, none)
OPTIONAL_RIG_KEYS = {"body_damping_nms"}


def load(path) -> Calibration:
    """An identified rig from a parameter file's `[rig]` table (written by `quad3dof identify
    --method twin`); every field is checked (InputError naming the file and the field)."""
    doc = tomlfile.read(path, "identified rig TOML file")
    rig = doc.get("rig")
    if not isinstance(rig, dict):
        raise InputError(f"{path}: rig", "a [rig] table (quad3dof identify --out FILE)", "missing")
    unknown = sorted(set(rig) - RIG_KEYS - OPTIONAL_RIG_KEYS - {"timestep_s"})
    if unknown:
        raise UnknownKey(f"{path}: rig.{unknown[0]}", unknown[0], RIG_KEYS | OPTIONAL_RIG_KEYS, "a rig parameter")
    missing = sorted(RIG_KEYS - set(rig))
    if missing:
        raise InputError(f"{path}: rig.{missing[0]}", "present", "missing")
    step = rig.get("timestep_s", 0.001)
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not 0 < step <= 0.01:
        raise InputError(f"{path}: rig.timestep_s", "a physics step in (0, 0.01] s", step)
    try:
        params = RigParameters(**{k: rig[k] for k in RIG_KEYS | (OPTIONAL_RIG_KEYS & set(rig))})
    except (InputError, TypeError) as exc:
        where = exc.where if isinstance(exc, InputError) else "rig"
        raise InputError(f"{path}: rig.{where}", exc.expected if isinstance(exc, InputError) else "valid values",
                         exc.found if isinstance(exc, InputError) else str(exc)) from None
    return Calibration(params, float(step), str(path))
