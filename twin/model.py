"""The rig model: loading models/quad3dof.xml and deriving its variants with MjSpec.

Every variant is the base MJCF plus a documented list of edits (`VARIANTS`); nothing is
copied.  `build(variant, free=...)` returns a `Rig`: the compiled MuJoCo model plus the
indices and rotor constants that the rest of the twin needs, all read from the model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

import mujoco
import numpy as np

from quad3dof.twin import calibration, meshes, rotors, variants
from quad3dof.core.errors import InputError

MODEL_PATH = variants.MODEL_PATH

AXES = variants.AXES
N_ROTORS = 4
# Added mass, paper section 5.4.3: 50 g on the roll axis, 100 g on the pitch axis.  The
# paper gives no positions; Fig. 12 shows the weights clamped on the arms.  We place them
# half-way along the arms (0.1 m from the pivot, in the arm plane z_B = 0): 50 g on the arm of
# rotor 4 (+y_B, it loads the roll axis) and 100 g on the arm of rotor 1 (+x_B, it loads
# the pitch axis).  Point masses on the arm axes: they change Ixx, Iyy, Izz (no products
# of inertia) and move the CG off the pivot axis, so gravity acts at zero attitude.
ADDED_MASSES = (
    ("added_roll", 0.050, (0.0, 0.1, 0.0)),  # [kg], [m] in the body frame
    ("added_pitch", 0.100, (0.1, 0.0, 0.0)),
)
_MASSLESS_KG = 1e-7  # MuJoCo refuses moving bodies with zero mass
_MASSLESS_INERTIA = 1e-10  # [kg m^2]


@dataclasses.dataclass(frozen=True)
class RotorConstants:
    """Rotor and mixer constants, all read from the compiled model.

    b and d are the controllers' model of the rotors (the mixer of eq. 5-8); the physics is
    the actuators' curves on the commanded speed W_i: thrust_i = thrust_at_ref_n[i] (W_i /
    ref_speed_rad_s)^n and yaw drag torque_i = drag_at_ref_nm[i] (W_i / ref_speed_rad_s)^n_d.

    Attributes:
        b: thrust factor of the mixer [N s^2/rad^2].
        d: drag factor of the mixer [N m s^2/rad^2].
        d_cg: arm length from the pivot axis to each rotor [m].
        inertia: rotor spin inertia I_rotor [kg m^2].
        spin: +1 for rotors turning CCW seen from above, -1 for CW, shape (4,).
        omega_mean_rpm: hover speed of the mixer, eq. (5-8) [rpm].
        omega_min_rpm: lowest speed the ESCs accept [rpm].
        omega_max_rpm: highest speed the ESCs accept [rpm].
        tau_s: first-order motor time constant, 0 for none [s].
        thrust_exponent: n of the thrust curve [-].
        ref_speed_rad_s: W0 of the thrust curve [rad/s].
        thrust_at_ref_n: each rotor's thrust at W0 [N], (4,).
        drag_at_ref_nm: each rotor's yaw drag torque at W0, signed by its spin (+ for CCW) [N m], (4,).
        drag_exponent: n_d of the drag curve [-].
    """

    b: float
    d: float
    d_cg: float
    inertia: float
    spin: tuple[int, int, int, int]
    omega_mean_rpm: float
    omega_min_rpm: float
    omega_max_rpm: float
    tau_s: float
    thrust_exponent: float
    ref_speed_rad_s: float
    thrust_at_ref_n: tuple[float, float, float, float]
    drag_at_ref_nm: tuple[float, float, float, float]
    drag_exponent: float

    def ctrl(self, omega_rad_s: float) -> float:
        """The thrust actuators' ctrl for a commanded speed: (W / W0)^n [-] (`rotors.actuator_ctrl`)."""
        return rotors.actuator_ctrl(omega_rad_s / self.ref_speed_rad_s, self.thrust_exponent, self.drag_exponent)[0]

    def drag_ctrl(self, omega_rad_s: float) -> float:
        """The drag actuators' ctrl for a commanded speed: (W / W0)^n_d [-] (`rotors.actuator_ctrl`)."""
        return rotors.actuator_ctrl(omega_rad_s / self.ref_speed_rad_s, self.thrust_exponent, self.drag_exponent)[1]

    @property
    def drag_arm_m(self) -> tuple[float, float, float, float]:
        """Each rotor's drag torque per N of thrust at W0, signed by its spin [m]."""
        return per_rotor([q / k for q, k in zip(self.drag_at_ref_nm, self.thrust_at_ref_n)])

    def thrust_n(self, omega_rad_s) -> np.ndarray:
        """Steady thrust of each rotor (4,) [N] at commanded speeds (4,) [rad/s]."""
        w = np.asarray(omega_rad_s, dtype=float) / self.ref_speed_rad_s
        return np.asarray(self.thrust_at_ref_n) * rotors.actuator_ctrl(w, self.thrust_exponent, self.drag_exponent)[0]

    def __post_init__(self) -> None:
        for name in ("b", "d", "d_cg", "inertia", "omega_mean_rpm", "omega_max_rpm"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RotorConstants.{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.omega_min_rpm < self.omega_max_rpm:
            raise ValueError("RotorConstants: need 0 <= omega_min_rpm < omega_max_rpm")
        if self.tau_s < 0:
            raise ValueError(f"RotorConstants.tau_s must be >= 0, got {self.tau_s}")
        for name in ("thrust_exponent", "drag_exponent", "ref_speed_rad_s"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"RotorConstants.{name} must be a finite number > 0, got {getattr(self, name)}")
        if len(self.thrust_at_ref_n) != 4 or not all(v > 0 for v in self.thrust_at_ref_n):
            raise ValueError(f"RotorConstants.thrust_at_ref_n must be 4 thrusts > 0, got {self.thrust_at_ref_n}")
        if len(self.drag_at_ref_nm) != 4 or any(a * s <= 0 for a, s in zip(self.drag_at_ref_nm, self.spin)):
            raise ValueError(f"RotorConstants.drag_at_ref_nm must follow the spin directions {self.spin}, "
                             f"got {self.drag_at_ref_nm}")


@dataclasses.dataclass(frozen=True)
class Rig:
    """A compiled variant of the rig and the indices into its MuJoCo arrays.

    Attributes:
        model: the compiled MuJoCo model.
        variant: the variant's name.
        free: the free gimbal axes, in roll, pitch, yaw order.
        qpos_adr: qpos address of each gimbal joint (roll, pitch, yaw), -1 when locked.
        dof_adr: dof address of each gimbal joint (roll, pitch, yaw), -1 when locked.
        rotor_dof_adr: dof address of each rotor spin joint, shape (4,).
        thrust_act: actuator ids of the thrust actuators, shape (4,).
        drag_act: actuator ids of the drag actuators, shape (4,).
        spin_act: actuator ids of the spin servos, shape (4,).
        quad_body: body id of the quadrotor frame.
        rotors: rotor and mixer constants.
        limits_rad: (low, high) stop of each gimbal joint, None where unlimited.
    """

    model: mujoco.MjModel
    variant: str
    free: tuple[str, ...]
    qpos_adr: tuple[int, int, int]
    dof_adr: tuple[int, int, int]
    rotor_dof_adr: tuple[int, int, int, int]
    thrust_act: tuple[int, int, int, int]
    drag_act: tuple[int, int, int, int]
    spin_act: tuple[int, int, int, int]
    quad_body: int
    rotors: RotorConstants
    limits_rad: tuple[tuple[float, float] | None, ...]

    @property
    def timestep_s(self) -> float:
        """Physics timestep [s]."""
        return float(self.model.opt.timestep)


def _set_massless(body: mujoco.MjsBody) -> None:
    body.mass = _MASSLESS_KG
    body.inertia = [_MASSLESS_INERTIA] * 3
    body.fullinertia = [math.nan] * 6


def _ideal(spec: mujoco.MjSpec) -> None:
    """Ideal pivot: massless rings, no lag, no friction, no stops, CG at the pivot.

    The CG moves to the pivot with the inertia about the pivot kept (parallel axes), so
    the body is exactly Table 1's rigid body rotating about its CG.
    """
    for name in ("yaw_ring", "pitch_ring"):
        _set_massless(spec.body(name))
    quad = spec.body("quad")
    h = np.asarray(quad.ipos, dtype=float)
    m = float(quad.mass)
    full = np.asarray(quad.fullinertia, dtype=float)  # ixx iyy izz ixy ixz iyz about CG
    tensor = np.array([[full[0], full[3], full[4]], [full[3], full[1], full[5]], [full[4], full[5], full[2]]])
    tensor += m * (float(h @ h) * np.eye(3) - np.outer(h, h))
    quad.ipos = [0.0, 0.0, 0.0]
    quad.fullinertia = [tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]]
    for axis in AXES:
        joint = spec.joint(axis)
        joint.frictionloss = 0.0
        joint.damping = [0.0, 0.0, 0.0]
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    for a in "xyz":
        spec.actuator(f"body_damping_{a}").biasprm[2] = 0.0
    set_motor_tau(spec, 0.0)


def _added_mass(spec: mujoco.MjSpec) -> None:
    """Paper section 5.4.3: point masses on the arms (see ADDED_MASSES)."""
    quad = spec.body("quad")
    for name, mass_kg, pos_m in ADDED_MASSES:
        child = quad.add_body(name=name, pos=list(pos_m))
        child.mass = mass_kg
        child.inertia = [1e-9] * 3  # a point mass (MuJoCo needs a positive inertia)
        child.ipos = [0.0, 0.0, 0.0]  # at the body's origin (MjSpec's default NaN put it at 2 pos_m)
        child.explicitinertial = True


set_motor_tau = calibration.set_motor_tau  # (its home is twin.calibration, with the other terms)


def _identity(spec: mujoco.MjSpec) -> None:
    del spec


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """Parameter perturbation of a variant (the comparison's Monte Carlo of model error).

    Attributes:
        inertia_scale: factors on the body's (Ixx, Iyy, Izz) about its CG [-].
        cg_height_m: height of the body's CG above the pivot [m] (None: unchanged).
        friction_scale: factor on every gimbal joint's Coulomb friction [-].
        motor_tau_s: motor time constant [s] (None: unchanged; ignored by variants without lag).
    """

    inertia_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    cg_height_m: float | None = None
    friction_scale: float = 1.0
    motor_tau_s: float | None = None

    def __post_init__(self) -> None:
        if len(self.inertia_scale) != 3 or not all(math.isfinite(v) and v > 0 for v in self.inertia_scale):
            raise ValueError(f"Perturbation.inertia_scale must be 3 positive factors, got {self.inertia_scale!r}")
        if self.cg_height_m is not None and not math.isfinite(self.cg_height_m):
            raise ValueError(f"Perturbation.cg_height_m must be finite, got {self.cg_height_m!r}")
        if not (math.isfinite(self.friction_scale) and self.friction_scale >= 0):
            raise ValueError(f"Perturbation.friction_scale must be >= 0, got {self.friction_scale!r}")
        if self.motor_tau_s is not None and not (math.isfinite(self.motor_tau_s) and self.motor_tau_s > 0):
            raise ValueError(f"Perturbation.motor_tau_s must be > 0, got {self.motor_tau_s!r}")

    def apply(self, spec: mujoco.MjSpec) -> None:
        """Edit the spec in place."""
        quad = spec.body("quad")
        full = list(quad.fullinertia)
        if not any(math.isnan(v) for v in full):
            quad.fullinertia = [full[0] * self.inertia_scale[0], full[1] * self.inertia_scale[1],
                                full[2] * self.inertia_scale[2], full[3], full[4], full[5]]
        if self.cg_height_m is not None:
            quad.ipos = [quad.ipos[0], quad.ipos[1], -self.cg_height_m]  # z_B is down
        for joint in spec.joints:
            if joint.name in AXES:
                joint.frictionloss = joint.frictionloss * self.friction_scale
        if self.motor_tau_s is not None and float(spec.numeric("motor_tau_s").data[0]) > 0:
            set_motor_tau(spec, self.motor_tau_s)


@dataclasses.dataclass(frozen=True)
class VariantSpec:
    """A named variant: edits to the base spec and the axes it leaves free."""

    name: str
    description: str
    edit: Callable[[mujoco.MjSpec], None]
    free: tuple[str, ...] = AXES


def _identified(spec: mujoco.MjSpec) -> None:
    """The rig's identified parameters (models/rig.toml) and the mixer constants they imply, on
    the MJCF at the MJCF's own physics step (1 kHz: every controller rate that divides it stays
    available; the fit's 5 ms step and 1 ms give the same scores within 2 points of NRMSE, see
    twin_fit.FIT_TIMESTEP_S; `run --params models/rig.toml` runs at the fit's step), with the
    mixer's hover speed at the rig's 3-DoF value (variants.RIG_HOVER_RPM)."""
    spec.numeric("omega_mean_rpm").data = [variants.RIG_HOVER_RPM]  # before the mixer's b is matched at it
    rig = calibration.load(variants.IDENTIFIED_PATH)
    dataclasses.replace(rig, timestep_s=float(spec.option.timestep)).apply(spec)


def _identified_added_mass(spec: mujoco.MjSpec) -> None:
    _identified(spec)
    _added_mass(spec)


_EDITS: dict[str, Callable[[mujoco.MjSpec], None]] = {
    "nominal": _identified, "handbook": _identity, "ideal": _ideal, "added-mass": _identified_added_mass,
    "roll": _identified, "pitch": _identified, "yaw": _identified, "roll-pitch": _identified,
}
VARIANTS: tuple[VariantSpec, ...] = tuple(VariantSpec(v.name, v.description, _EDITS[v.name], v.free)
                                          for v in variants.VARIANTS)
VARIANT_NAMES = variants.NAMES


def variant_spec(name: str) -> VariantSpec:
    """Look a variant up by name, raising InputError naming the allowed values."""
    for v in VARIANTS:
        if v.name == name:
            return v
    raise InputError("variant", f"one of {', '.join(VARIANT_NAMES)}", name)


def parse_axes(text: str | Sequence[str], where: str = "free") -> tuple[str, ...]:
    """Parse a set of gimbal axes ("roll,pitch" or a sequence) into roll, pitch, yaw order."""
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else [str(s) for s in text]
    items = [s for s in items if s]
    bad = [s for s in items if s not in AXES]
    if bad or not items or len(set(items)) != len(items):
        raise InputError(where, "distinct axes from roll, pitch, yaw (e.g. roll,pitch)", text)
    return tuple(a for a in AXES if a in items)


def load_spec(path: Path | str = MODEL_PATH) -> mujoco.MjSpec:
    """Parse the base MJCF, raising InputError when it cannot be read."""
    try:
        return mujoco.MjSpec.from_file(str(path))
    except (OSError, ValueError) as exc:  # MuJoCo raises ValueError on parse errors
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(str(path), "a readable MJCF model", first) from None


#: the body each gimbal joint turns, and the joint's axis in that body's frame
LOCKED_BODY = {"roll": ("quad", (1.0, 0.0, 0.0)), "pitch": ("pitch_ring", (0.0, 1.0, 0.0)),
               "yaw": ("yaw_ring", (0.0, 0.0, 1.0))}


def build_spec(variant: str = "nominal", free: Sequence[str] | None = None, path: Path | str = MODEL_PATH,
               perturbation: Perturbation | None = None,
               parameters: calibration.RigParameters | calibration.Calibration | None = None,
               locked_rad: Sequence[float] | None = None) -> tuple[mujoco.MjSpec, VariantSpec, tuple[str, ...]]:
    """Apply a variant's edits (then identified parameters, then a perturbation) and lock the
    axes that are not free.

    Args:
        parameters: identified terms (RigParameters), or an identified rig (a Calibration: its
            terms, physics step and mixer constants), applied after the variant's edits.
        locked_rad: the angle each locked axis is welded at (roll, pitch, yaw) [rad]; default 0
            (a rig log's locked axes read a few degrees).

    Returns:
        The edited spec, the variant and the free axes.
    """
    vs = variant_spec(variant)
    spec = load_spec(path)
    vs.edit(spec)
    if parameters is not None:
        parameters.apply(spec)
    if perturbation is not None:
        perturbation.apply(spec)
    set_motor_tau(spec, float(spec.numeric("motor_tau_s").data[0]))  # the spin servos' gain at the spec's step
    free_axes = vs.free if free is None else parse_axes(free)
    if free is not None and variant not in variants.FULL \
            and set(free_axes) - set(vs.free):
        raise InputError("free", f"a subset of the axes variant {variant!r} leaves free ({','.join(vs.free)})",
                         ",".join(free_axes))
    for i, axis in enumerate(AXES):
        if axis not in free_axes:
            spec.delete(spec.joint(axis))  # welds the ring or body to its parent, at 0 unless locked_rad says
            angle = 0.0 if locked_rad is None else float(locked_rad[i])
            if angle:
                body, ax = LOCKED_BODY[axis]
                half = 0.5 * angle
                spec.body(body).quat = [math.cos(half)] + [math.sin(half) * c for c in ax]
    return spec, vs, free_axes


def build(variant: str = "nominal", free: Sequence[str] | None = None, path: Path | str = MODEL_PATH,
          perturbation: Perturbation | None = None,
          parameters: calibration.RigParameters | calibration.Calibration | None = None) -> Rig:
    """Compile a variant of the rig.

    Args:
        variant: one of VARIANT_NAMES.
        free: gimbal axes left free (default: the variant's).
        path: the base MJCF.
        perturbation: parameter changes applied after the variant's edits.
        parameters: identified terms or an identified rig (see build_spec).

    Returns:
        The compiled rig with its indices and rotor constants.
    """
    spec, vs, free_axes = build_spec(variant, free, path, perturbation, parameters)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise InputError(str(path), "an MJCF model that compiles", str(exc).splitlines()[0]) from None
    return rig_from_model(model, vs.name, free_axes)


def _numeric(model: mujoco.MjModel, name: str) -> np.ndarray:
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if nid < 0:
        raise InputError(f"model <custom> numeric {name!r}", "present")
    adr, size = model.numeric_adr[nid], model.numeric_size[nid]
    return np.array(model.numeric_data[adr:adr + size])


_T = TypeVar("_T")


def per_axis(xs: Sequence[_T]) -> tuple[_T, _T, _T]:
    """(roll, pitch, yaw) of a list built over AXES."""
    roll, pitch, yaw = xs
    return roll, pitch, yaw


def per_rotor(xs: Sequence[_T]) -> tuple[_T, _T, _T, _T]:
    """Rotors 1-4 of a list built over range(N_ROTORS)."""
    r1, r2, r3, r4 = xs
    return r1, r2, r3, r4


def rig_from_model(model: mujoco.MjModel, variant: str, free: tuple[str, ...]) -> Rig:
    qpos_adr: list[int] = []
    dof_adr: list[int] = []
    limits: list[tuple[float, float] | None] = []
    for axis in AXES:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, axis)
        if jid < 0:
            qpos_adr.append(-1)
            dof_adr.append(-1)
            limits.append(None)
            continue
        qpos_adr.append(int(model.jnt_qposadr[jid]))
        dof_adr.append(int(model.jnt_dofadr[jid]))
        low, high = (float(x) for x in model.jnt_range[jid])
        limits.append((low, high) if model.jnt_limited[jid] else None)

    b = float(_numeric(model, "thrust_factor_b")[0])
    d = float(_numeric(model, "drag_factor_d")[0])
    omega_range = _numeric(model, "omega_range_rpm")
    tau_s = float(_numeric(model, "motor_tau_s")[0])
    quad = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "quad")

    rotor_dof, thrust_act, drag_act, spin_act, spins, arms = [], [], [], [], [], []
    for i in range(1, N_ROTORS + 1):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"rotor{i}")
        bid = model.jnt_bodyid[jid]
        rotor_dof.append(int(model.jnt_dofadr[jid]))
        # spin direction: the rotor joint axis in the body frame; up (-z_B) means CCW seen from above
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, model.body_quat[bid])
        axis_quad = mat.reshape(3, 3) @ model.jnt_axis[jid]
        spins.append(1 if axis_quad[2] < 0 else -1)
        arms.append(float(np.hypot(*model.body_pos[bid][:2])))
        ta = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"thrust{i}")
        da = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"drag{i}")
        sa = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"spin{i}")
        if da < 0:
            raise InputError("model actuators", f"a drag actuator drag{i} (the rotor's yaw drag torque)", "missing")
        thrust_act.append(ta)
        drag_act.append(da)
        spin_act.append(sa)
        gear = model.actuator_gear[ta]
        if not np.allclose(gear, [0, 0, -1, 0, 0, 0]):
            raise InputError(f"model actuator thrust{i} gear", "0 0 -1 0 0 0 (a force along -z_B)",
                             " ".join(f"{g:.8g}" for g in gear))
        # the drag torque must follow the spin: CCW (spin up) -> reaction about +z_B
        gear = model.actuator_gear[da]
        if not np.allclose(gear, [0, 0, 0, 0, 0, spins[-1]]):
            raise InputError(f"model actuator drag{i} gear", f"0 0 0 0 0 {spins[-1]:+d} (the rotor's spin)",
                             " ".join(f"{g:.8g}" for g in gear))
        for a, what, unit in ((ta, "thrust", "N"), (da, "drag torque", "N m")):
            if not model.actuator_gainprm[a, 0] > 0:
                raise InputError(f"model actuator {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)} gainprm",
                                 f"the {what} at the reference speed > 0 [{unit}]", float(model.actuator_gainprm[a, 0]))
    if max(arms) - min(arms) > 1e-9:
        raise InputError("model rotor bodies", "all four rotors at the same arm length", arms)
    meshes.dimensions(model)  # what a recording draws the rig from: refused here, before any run
    for ta in thrust_act + drag_act:  # the lag is the rotor speed's (twin.rotors), not the actuators'
        if model.actuator_dyntype[ta] != mujoco.mjtDyn.mjDYN_NONE:
            raise InputError(f"model actuator {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, ta)} dyntype",
                             "none (thrust and drag follow the rotor's lagged speed, twin/rotors.py)",
                             int(model.actuator_dyntype[ta]))
    rotor1 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "rotor1")
    inertia = float(model.body_inertia[model.jnt_bodyid[rotor1]][2])
    rotors = RotorConstants(
        b=b, d=d, d_cg=arms[0], inertia=inertia, spin=per_rotor(spins),
        omega_mean_rpm=float(_numeric(model, "omega_mean_rpm")[0]),
        omega_min_rpm=float(omega_range[0]), omega_max_rpm=float(omega_range[1]), tau_s=tau_s,
        thrust_exponent=float(_numeric(model, "thrust_exponent")[0]),
        ref_speed_rad_s=float(_numeric(model, "thrust_ref_speed_rad_s")[0]),
        thrust_at_ref_n=per_rotor([float(model.actuator_gainprm[a, 0]) for a in thrust_act]),
        drag_at_ref_nm=per_rotor([float(model.actuator_gainprm[a, 0] * model.actuator_gear[a, 5]) for a in drag_act]),
        drag_exponent=float(_numeric(model, "drag_exponent")[0]))
    return Rig(model=model, variant=variant, free=free, qpos_adr=per_axis(qpos_adr), dof_adr=per_axis(dof_adr),
               rotor_dof_adr=per_rotor(rotor_dof), thrust_act=per_rotor(thrust_act), drag_act=per_rotor(drag_act),
               spin_act=per_rotor(spin_act),
               quad_body=quad, rotors=rotors, limits_rad=tuple(limits))


def body_damping_nms(m: mujoco.MjModel) -> np.ndarray:
    """The body dampers' coefficients about x_B, y_B, z_B (3,) [N m s/rad] (the MJCF's
    `body_damping_*` actuators: torque -c w_axis from their affine velocity bias)."""
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"body_damping_{a}") for a in "xyz"]
    if min(ids) < 0:
        raise InputError("model", "an MJCF with the actuators body_damping_x, _y, _z", "a model without them")
    return np.array([-float(m.actuator_biasprm[i, 2]) for i in ids])
