"""What an export carries: the rig's whole command chain as named constants.

A `Chain` is built from a designed controller (`control.designs.Design`) and the rig's rotor
constants: the controller's gains and limits, the mixer of eq. (5-8), the ESC clip and the
rpm -> ESC duty map of the rig (rig-data README, `rpm2duty_Emax`).  Code generation and the
float32 reference both read it, so the C and the reference are written from one table.

Finite-horizon gains: the authors' design (`lqir-dg-authors`) integrates Riccati ODEs over
15 s and runs P(0) as constant gains, as the rig did; the export carries those constant
gains.  Every registered controller runs constant gains, so every one is exportable; a
controller object of another class is refused by name.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quad3dof.control.adrc import Adrc
from quad3dof.control.dobc import Dobc
from quad3dof.control.feedback import MimoFeedback, StateFeedback
from quad3dof.control.pid import Pid
from quad3dof.core.errors import InputError
from quad3dof.twin.mixer import Mixer
from quad3dof.twin.units import RPM_PER_RAD_S
from quad3dof.twin.variants import AXES

#: the rig's ESC map "rpm2duty_Emax" (rig-data README): (rpm, duty in [0, 1]), linear in between
RPM2DUTY_EMAX = ((1201.0, 0.50), (2305.0, 0.55), (3096.0, 0.60), (3930.0, 0.65), (4118.0, 0.70), (4555.0, 0.75),
                 (5122.0, 0.80), (5552.0, 0.85), (5957.0, 0.90), (6291.0, 0.95), (6360.0, 1.00))
#: the ESC's PWM counts per full duty (analogWrite, 8 bit) [-]
DUTY_FULL_SCALE = 255
KINDS = ("state_feedback", "mimo", "pid", "adrc", "dobc")


@dataclasses.dataclass(frozen=True)
class Constant:
    """A named constant of the exported chain.

    Attributes:
        name: C name without the QUAD3DOF_ prefix (e.g. K_ROLL_RATE).
        value: its value (float64; the C carries its float32 rounding).
        unit: unit in brackets' words (e.g. "rad/s^2 per rad").
        doc: what it is and where it comes from.
    """

    name: str
    value: float
    unit: str
    doc: str

    def __post_init__(self) -> None:
        if not (isinstance(self.value, float) and math.isfinite(self.value)):
            raise InputError(f"constant {self.name}", "a finite number", self.value)


@dataclasses.dataclass(frozen=True)
class Chain:
    """The exported chain.

    Attributes:
        controller: registered controller name.
        kind: one of KINDS (the C step's structure).
        period_s: controller period [s].
        constants: named constants (gains, limits, mixer, clip, duty map).
        flags: structural switches (e.g. HAS_U_MAX, HAS_RATE_INTEGRAL) as 0/1.
        source: where the numbers come from (preset, gains file, fit, variant), one line each.
    """

    controller: str
    kind: str
    period_s: float
    constants: tuple[Constant, ...]
    flags: tuple[tuple[str, int], ...]
    source: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError("kind", f"one of {', '.join(KINDS)}", self.kind)
        names = [c.name for c in self.constants]
        if len(set(names)) != len(names):
            raise InputError("constants", "distinct names", names)

    def value(self, name: str) -> float:
        """A constant's value."""
        for c in self.constants:
            if c.name == name:
                return c.value
        raise KeyError(name)

    def flag(self, name: str) -> int:
        """A flag's value (0 when absent)."""
        return dict(self.flags).get(name, 0)


def esc_rpm(counts: int) -> float:
    """The rotor speed an ESC runs at for a PWM duty of `counts` / DUTY_FULL_SCALE [rpm]: the rig's
    rpm2duty_Emax read backwards, linear between its breakpoints; 0 (stopped) below its lowest duty
    (the starter's 110/255 arms the ESCs without turning them), its top speed above the highest."""
    d = counts / DUTY_FULL_SCALE
    rpm, duty = zip(*RPM2DUTY_EMAX)
    if d < duty[0]:
        return 0.0
    return float(np.interp(d, duty, rpm))


def _c(name: str, value, unit: str, doc: str) -> Constant:
    return Constant(name, float(value), unit, doc)


def _per_axis(prefix: str, values, unit: str, doc: str) -> list[Constant]:
    return [_c(f"{prefix}_{a.upper()}", v, unit, f"{doc} ({a})") for a, v in zip(AXES, values)]


def _to_torque(t: np.ndarray, unit: str = "N m per rad/s^2",
               doc: str = "acceleration command -> body torque, inv([[G3, G4], [G4, G11]]) and 1/G8 (conventions.md)"
               ) -> list[Constant]:
    return [_c(f"TO_TORQUE_{'LMN'[i]}_{AXES[j].upper()}", t[i, j], unit, doc) for i in range(3) for j in range(3)]


def _u_max(u_max: float | None) -> tuple[list[Constant], list[tuple[str, int]]]:
    if u_max is None:
        return [], [("HAS_U_MAX", 0)]
    return [_c("U_MAX", u_max, "rad/s^2", "acceleration command limit; integrators stop while saturated")], \
        [("HAS_U_MAX", 1)]


def _controller(name: str, ctl) -> tuple[str, list[Constant], list[tuple[str, int]]]:
    """Kind, constants and flags of a controller object."""
    if isinstance(ctl, StateFeedback):
        k = ctl.gains
        cols = ("RATE", "ANGLE", "INT", "RATE_INT")
        units = ("rad/s^2 per rad/s", "rad/s^2 per rad", "rad/s^2 per rad s", "rad/s^2 per rad")
        consts = [_c(f"K_{AXES[i].upper()}_{cols[j]}", k[i, j], units[j],
                     f"state feedback on (rate, angle - ref, int(angle - ref), int(rate)), column {j + 1}")
                  for i in range(3) for j in range(k.shape[1])]
        um, fl = _u_max(ctl.u_max)
        return "state_feedback", consts + um + _to_torque(ctl.to_torque), fl + [
            ("HAS_ANTI_WINDUP", int(ctl.u_max is not None)), ("HAS_RATE_INTEGRAL", int(k.shape[1] == 4))]
    if isinstance(ctl, MimoFeedback):
        order = ("P", "E_ROLL", "Z_ROLL", "Q", "E_PITCH", "Z_PITCH", "R", "E_YAW", "Z_YAW")
        consts = [_c(f"K_{'LMN'[i]}_{order[j]}", ctl.gains[i, j], "N m per state unit",
                     "coupled 9-state game, torque = -K x") for i in range(3) for j in range(9)]
        return "mimo", consts, []
    if isinstance(ctl, Dobc):
        _, consts, fl = _controller(name, ctl.inner)
        consts = [c for c in consts if not c.name.startswith("TO_TORQUE")]
        observe = [(f"DOB_OBSERVE_{a.upper()}", int(o)) for a, o in zip(AXES, ctl.observed)]
        return "dobc", consts + [_c("DOB_ALPHA", ctl.q_alpha, "-", "Q-filter step T w_q / (1 + T w_q), "
                                    f"w_q = {ctl.gains.omega_q:g} rad/s")] + _to_torque(ctl.to_torque), fl + observe
    if isinstance(ctl, Pid):
        g = ctl.gains
        consts = (_per_axis("KP", g.kp, "1/s^2", "PID proportional gain")
                  + _per_axis("KI", g.ki, "1/s^3", "PID integral gain")
                  + _per_axis("KD", g.kd, "1/s", "PID derivative gain on -rate")
                  + [_c("D_ALPHA", ctl.derivative_alpha, "-",
                        f"derivative filter step T / (tau + T), tau = {g.tau_d_s:g} s")])
        um, fl = _u_max(g.u_max)
        return "pid", consts + um + _to_torque(ctl.to_torque), fl
    if isinstance(ctl, Adrc):
        ag = ctl.gains
        consts = (_per_axis("KP", ctl.kp, "1/s^2", "ADRC w_c^2")
                  + _per_axis("KD", ctl.kd, "1/s", "ADRC 2 w_c")
                  + [_c("B0", ag.b0, "-", "ADRC input gain estimate")])
        for i, (a, (phi, gam)) in enumerate(zip(AXES, ctl.observer)):
            for m, mat in (("PHI", phi), ("GAM", gam)):
                consts += [_c(f"{m}_{a.upper()}_{r}{c}", mat[r, c], "-", f"ESO exact discretization "
                              f"(w_o = {ag.omega_o[i]:g} rad/s), {m} row {r} col {c}") for r in range(2)
                           for c in range(2)]
        um, fl = _u_max(ag.u_max)
        return "adrc", consts + um + _to_torque(ctl.to_torque), fl
    raise InputError("controller", "a controller with constant gains (state feedback, MIMO game, PID, ADRC, "
                     "DOBC)", f"{name} ({type(ctl).__name__}: no C export for it)")


def from_design(name: str, controller, mixer: Mixer, period_s: float, source: tuple[str, ...],
                integrator_enable_s: float = 0.0) -> Chain:
    """The chain of a designed controller on a rig's mixer.

    Args:
        name: the registered controller name.
        controller: the designed controller object (`Design.controller`).
        mixer: the rig's mixer (eq. 5-8, hover speed, ESC range).
        period_s: controller period [s].
        source: lines naming the preset, gains file, fit and variant.
        integrator_enable_s: time from reset before the integrators run [s] (the twin's
            controllers integrate from the first tick: 0; the rig's models gated them at 5 s,
            behind the ESC starter).
    """
    if not (math.isfinite(integrator_enable_s) and integrator_enable_s >= 0):
        raise InputError("integrator_enable_s", "a time >= 0 [s]", integrator_enable_s)
    kind, consts, flags = _controller(name, controller)
    r = mixer.rotors
    common = _common(period_s, _c("INTEGRATOR_ENABLE_TICKS", round(integrator_enable_s / period_s), "ticks",
                                  f"integrators run from this tick on ({integrator_enable_s:g} s)"),
                     (_c("MIX_A", 1.0 / (2.0 * r.b * r.d_cg), "rad^2/s^2 per N m",
                         "eq. (5-8): 1 / (2 b d_cg), roll and pitch"),
                      _c("MIX_C", 1.0 / (4.0 * r.d), "rad^2/s^2 per N m", "eq. (5-8): 1 / (4 d), yaw")),
                     mixer.hover_rpm, (r.omega_min_rpm, r.omega_max_rpm), "ESC clip")
    return Chain(name, kind, float(period_s), tuple(common + consts + _duty()), tuple(flags), tuple(source))


def _common(period_s: float, enable: Constant, mix: tuple[Constant, Constant], hover_rpm: float,
            rpm_range: tuple[float, float], clip: str) -> list[Constant]:
    """The constants every chain has: period, integrator enable, mixer, hover, rpm clip."""
    return [
        _c("PERIOD_S", period_s, "s", "controller period (integrator step)"),
        enable,
        *mix,
        _c("HOVER2", (hover_rpm / RPM_PER_RAD_S) ** 2, "rad^2/s^2", f"hover speed squared, Om = {hover_rpm:g} rpm"),
        _c("RPM_PER_RAD_S", RPM_PER_RAD_S, "rpm per rad/s", "60 / (2 pi)"),
        _c("RPM_MIN", rpm_range[0], "rpm", f"{clip}, low"),
        _c("RPM_MAX", rpm_range[1], "rpm", f"{clip}, high"),
    ]


def _duty() -> list[Constant]:
    duty = []
    for i, (rpm, d) in enumerate(RPM2DUTY_EMAX):
        duty.append(_c(f"DUTY_RPM_{i}", rpm, "rpm", "rpm2duty_Emax breakpoint (rig-data README)"))
        duty.append(_c(f"DUTY_{i}", d, "-", "rpm2duty_Emax duty at the breakpoint"))
    for i in range(len(RPM2DUTY_EMAX) - 1):
        (r0, d0), (r1, d1) = RPM2DUTY_EMAX[i], RPM2DUTY_EMAX[i + 1]
        duty.append(_c(f"DUTY_SLOPE_{i}", (d1 - d0) / (r1 - r0), "1/rpm", "rpm2duty_Emax slope of the segment"))
    duty.append(_c("DUTY_FULL_SCALE", DUTY_FULL_SCALE, "counts", "PWM counts at duty 1 (analogWrite)"))
    return duty


def from_rig(name: str, gains, enable_ticks, u_max: float, inputs, hover_rpm: float, rpm_range: tuple[float, float],
             period_s: float, source: tuple[str, ...]) -> Chain:
    """The chain of a rig log's own per-axis state feedback (rig-data README, "Controller chain
    on the rig"), as `control.rig_chain` reads it from the log's manifest entry.

    The rig computes u = K . (e, e_dot, int e, int e_dot) with e = set-point - angle and
    e_dot = -Euler rate (its PIDs the same with K = (kp, kd, ki, 0)), limits u at +-u_max with
    no anti-windup, divides it by the authors' input constants into Omega^2 units U and
    allocates Omega_i^2 = hover^2 + U/2 (roll, pitch) +- U3/4 (yaw).  In the exported chain's
    terms: K_ANGLE, K_RATE, K_INT, K_RATE_INT are the four columns (its e and integrals have the
    other sign, and so does its -(...)), the acceleration-to-torque map is diag(1 / inputs) (the
    "torques" are U [(rad/s)^2]), MIX_A = 1/2, MIX_C = 1/4.

    Args:
        name: the log's controller name (manifest).
        gains: (3, 4) K per axis on (e, e_dot, int e, int e_dot) [rad/s^2 per rad, per rad/s,
            per rad s, per rad]; zero rows for the locked axes.
        enable_ticks: (3,) the tick from which each axis integrates [ticks].
        u_max: limit of u [rad/s^2] (inf: none).
        inputs: (3,) divisors from u to Omega^2 units [rad/s^2 per (rad/s)^2].
        hover_rpm: hover speed [rpm].
        rpm_range: the rotor commands' clip [rpm] (controller-side and ESC limits together).
        period_s: controller period [s].
        source: lines naming the log and its manifest.
    """
    k = np.asarray(gains, dtype=float)
    ticks = [int(t) for t in enable_ticks]
    if k.shape != (3, 4) or not np.all(np.isfinite(k)):
        raise InputError("gains", "a finite (3, 4) matrix", k.shape)
    if len(ticks) != 3 or min(ticks) < 0:
        raise InputError("enable_ticks", "3 ticks >= 0", ticks)
    cols = (("ANGLE", 0, "rad/s^2 per rad"), ("RATE", 1, "rad/s^2 per rad/s"), ("INT", 2, "rad/s^2 per rad s"),
            ("RATE_INT", 3, "rad/s^2 per rad"))
    consts = [_c(f"K_{a.upper()}_{col}", k[i, j], unit, f"the rig's gain on {('e', 'e_dot', 'int e', 'int e_dot')[j]}")
              for i, a in enumerate(AXES) for col, j, unit in cols]
    limited = not math.isinf(u_max)
    um = [_c("U_MAX", u_max, "rad/s^2", "the rig's limit of u; its integrators run on while saturated")] \
        if limited else []
    flags = [("HAS_U_MAX", int(limited)), ("HAS_ANTI_WINDUP", 0), ("HAS_RATE_INTEGRAL", int(np.any(k[:, 3] != 0.0)))]
    per_axis = len(set(ticks)) > 1
    if per_axis:
        flags.append(("HAS_AXIS_ENABLE", 1))
        consts += [_c(f"INTEGRATOR_ENABLE_TICKS_{a.upper()}", t, "ticks", f"{a} integrates from this tick on")
                   for a, t in zip(AXES, ticks)]
    consts += _to_torque(np.diag(1.0 / np.asarray(inputs, dtype=float)), "(rad/s)^2 per rad/s^2",
                         "the rig's u -> U in Omega^2 units: 1 / (A3, B3, C2) or as the manifest says")
    common = _common(period_s, _c("INTEGRATOR_ENABLE_TICKS", max(ticks), "ticks", "integrators run from this tick on" +
                                  (" (the last axis's)" if per_axis else "")),
                     (_c("MIX_A", 0.5, "-", "the rig's allocation: Omega^2 = hover^2 +- U1/2, U2/2 (roll, pitch)"),
                      _c("MIX_C", 0.25, "-", "the rig's allocation: +- U3/4 (yaw)")),
                     hover_rpm, rpm_range, "controller-side and ESC clip")
    return Chain(name, "state_feedback", float(period_s), tuple(common + consts + um + _duty()), tuple(flags),
                 tuple(source))
