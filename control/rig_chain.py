"""The rig's own controller chain (rig-data README, "Controller chain on the rig"), so that
a closed-loop rig log can be re-run on the twin with the gains that ran on the rig.

Per axis, e = set-point - angle [rad] and e_dot = -Euler rate [rad/s] (the UM7 streams
Euler-angle rates).  The control law gives u [rad/s^2]:

- state feedback (lqir-dg, lqir, lqr): u = K . (e, e_dot, int e, int e_dot), `gains_<axis>`
  on `state_order`;
- pid (and pid-dobc): u = kp e + ki int e + kd D, with D = -Euler rate, or the finite
  difference of e where the structure says "Derivative block" (a Simulink Derivative block:
  0 on the first tick);
- adrc: the Simulink discrete ADRC block (`control.adrc.AdrcBlock`: b0, omega_c, omega_o, Ts)
  on the angle, in degrees where the structure says so;
- the early RCP PID runs (`gains_unit` set): the PID output is already the Omega^2
  differential, with no division by the input constants and no limit.

Integrators switch on at `integrator_enable_s` (yaw: `yaw_integrator_enable_s`; PIDs without
one run from t = 0, as the manifest says; "pitch integral gated at 5 s" gates pitch only) and
lag one tick (int e(k) = sum_{j<k} e_j T).  u is limited at +-`u_saturation`, divided by the
authors' input constants (A3, B3, C2) into Omega^2 units and split as
Omega1^2 = (U4 + U3 + 2 U2) / 4, Omega3^2 = (U4 + U3 - 2 U2) / 4,
Omega2^2 = (U4 - U3 + 2 U1) / 4, Omega4^2 = (U4 - U3 - 2 U1) / 4, U4 = 4 hover^2
(negative -> 0), clipped to `omega_saturation_rpm` and then to the ESC path's [1300, 6000]
rpm; before the motors start every rotor gets the same speed (no torque).

Disturbances ([log.disturbance]):

- `game`: the disturbance player d = K_d . (e, e_dot, int e, int e_dot), with its own
  integrators (gated at 5 s; int e held at or above DIST_INT_E_MIN, see there), K_d from
  `disturbance_gains_<axis>` or, where the entry gives none (the "set-B disturbance gains"
  of the PID, LQR, LQIR, ADRC and PID-DOBC runs), computed by `control.authors` from the set-B
  weights SET_B_WEIGHTS_LOG10.  d is added to u before the limit (state feedback, PID:
  `LQIDG.slx`), or after the ADRC block's own limit with no further limit (the ADRC runs);
  a disturbance of unit (rad/s)^2 (LQR_d_1) is d / (A3, B3) added to the rad/s^2 signal, as the
  rig did.  With the rig's signs d adds to the control: the rig's "worst-case" disturbance
  raised its loop gain by R / R_d (K_d = K R / R_d) instead of opposing it.
- `rotor-speed step`: `values` [rad/s or rpm] added to the rotor commands for
  start_s < t < end_s, after the controller-side limit and before the ESC's.

Structure notes the manifest gives only in prose are read from a fixed list of its phrases
(STRUCTURE_PHRASES): roll divided by B3 instead of A3, the derivative block, the degrees of the
ADRC input, the gated pitch integral.  Left out: roll_pitch_4's inferred 1/2 factor on the
Omega^2 command (with it the identified twin falls to the pitch stop, 52 deg RMSE, without it
4.5 deg: the run does not bear the factor out) and the PID-DOBC's "DOBC" branch, an LQR term
of at most 18 (rad/s)^2 in Omega^2 units (<= 0.2 rpm at the 2050 rpm hover).  Refused by
`supported`: the MIMO chain (its 4 x 12 gain matrix is not in the manifest) and disturbances of
other kinds.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quad3dof.control import authors
from quad3dof.control.adrc import AdrcBlock
from quad3dof.twin.model import AXES
from quad3dof.twin.units import RAD_S_PER_RPM, RPM_PER_RAD_S

#: The authors' identified constants used by every controller of theirs (rig-data README table):
#: the chain divides its accelerations by A3, B3, C2
AUTHORS_CONSTANTS = {"A1": 6.52173, "A2": -1.56517, "A3": 5.18692e-5, "A4": 2.49994e-3, "A5": -0.259646,
                     "A6": 1.37409, "B1": 4.36027, "B2": 1.57069, "B3": 6.9083e-5, "B4": -2.74842e-3,
                     "B5": 0.595980, "B6": 4.42876, "C1": 0.0856557, "C2": 1.26916e-6, "C3": 0.178563}

SUPPORTED = ("lqir-dg", "lqir", "lqr", "pid", "adrc", "pid-dobc")
STATE = ("e", "e_dot", "int_e", "int_e_dot")
ESC_RPM = (1300.0, 6000.0)  # the ESC path's rpm saturation (rig-data README, "The rig")
DIST_GATE_S = 5.0  # the disturbance player's integrators: "x_a integrals gated at 5 s" (manifest)
#: the disturbance player's int e is held at or above -0.2 rad s: ADRC_d_1's logged pitch_d
#: stops integrating there for 0.4 s and stays 0.349 rad s x K_d above an unlimited
#: integral for the rest of the run (its roll, and LQR_d_1's and LQIR_d_1's logged d up to
#: int e = +1.0, follow K_d . x_a to 1e-4 rad/s^2); no upper limit is seen.
DIST_INT_E_MIN = -0.2  # [rad s]
#: the LQIR-DG "set B" weights (manifest: data_film.mat and LQIDG_d_1.mat weights_log10,
#: "Weights (set B)"): roll Q w[0:4], pitch Q w[4:8], R_d = 10^w[8]
SET_B_WEIGHTS_LOG10 = (2.6085, 1.8193, 1.9193, -5.631, 1.7385, 2.6193, 2.6193, -5.631, 0.106)
#: manifest `structure` phrases this chain acts on (each the manifest's own words)
STRUCTURE_PHRASES = {
    "roll_by_b3": ("divided by B3 (not A3 for roll)", "the whole u vector / B3"),
    "difference": ("Derivative block", "PID as in PID_roll_pitch_data"),
    "degrees": ("angle in DEGREES",),
    "pitch_gated": ("pitch integral gated at 5 s",),
}


def _says(c: dict, key: str) -> bool:
    text = str(c.get("structure", ""))
    return any(p in text for p in STRUCTURE_PHRASES[key])


def set_b_disturbance_gains() -> dict[str, np.ndarray]:
    """K_d (4,) per axis (roll, pitch) of the set-B weights, by the authors' computation."""
    w = np.asarray(SET_B_WEIGHTS_LOG10)
    a, b = authors.double_integrator_4state()
    return {axis: authors.nash_rde(a, b, 10.0 ** w[sl], 1.0, 10.0 ** w[8]).K_d[0]
            for axis, sl in (("roll", slice(0, 4)), ("pitch", slice(4, 8)))}


def supported(desc: dict | None) -> str | None:
    """None when the log's chain can be re-run, else the reason it cannot."""
    if not desc or "controller" not in desc:
        return "no [log.controller] description"
    c = desc["controller"]
    if c.get("name") not in SUPPORTED:
        return f"controller {c.get('name')!r} is not re-run (supported: {', '.join(SUPPORTED)})"
    if c.get("state_order") and list(c["state_order"]) != list(STATE[: len(c["state_order"])]):
        return ("a MIMO chain (Omega = K . x_a on the 12-state order): the manifest gives neither its 4 x 12 gain "
                "matrix ('Gain matrix not stored in the repository') nor the 12-state model linearised at 3500 rpm "
                "(Quadcopter_system.m) and the game's solver that its weights_log10 would need")
    axes = [a for a in desc.get("free", []) if a != "yaw"]
    if "disturbance" in desc:
        dist = desc["disturbance"]
        kind = dist.get("type")
        if kind == "rotor-speed step":
            if not all(k in dist for k in ("start_s", "end_s", "values")) or dist.get("unit") not in ("rad/s", "rpm"):
                return "a rotor-speed step without start_s, end_s, values and unit (rad/s or rpm)"
        elif kind != "game":
            return f"its {kind} disturbance is not replayed (game and rotor-speed step disturbances are)"
        elif dist.get("unit") not in (None, "rad/s^2", "(rad/s)^2"):
            return f"a game disturbance in {dist.get('unit')!r} (rad/s^2 or (rad/s)^2 are replayed)"
    for a in axes:
        if c.get("name") in ("pid", "pid-dobc"):
            if f"{a}_kp" not in c:
                return f"no {a}_kp"
        elif c.get("name") == "adrc":
            if not all(k in c for k in ("b0", "omega_c", "omega_o")) or c.get("model_type") != "second-order":
                return "an ADRC without b0, omega_c, omega_o or a second-order model_type"
        elif f"gains_{a}" not in c:
            return f"no gains_{a}"
    if "hover_rpm" not in c:
        return "no hover_rpm"
    return None


@dataclasses.dataclass(frozen=True)
class ChainSettings:
    """A log's chain as read from its manifest entry.

    Attributes:
        law: "state", "pid" or "adrc".
        k: (3, 4) gains on (e, D or e_dot, int e, int e_dot) [rad/s^2 per rad, per rad/s, per rad s,
            per rad] (Omega^2 units for the RCP PIDs).
        kd: (3, 4) disturbance gains, same order (zero: no game disturbance).
        difference: the PID's D is the finite difference of e (else -Euler rate).
        t_int: integrator enable time per axis [s].
        u_max: limit of u [rad/s^2].
        inputs: divisors from u to Omega^2 units per axis [rad/s^2 per (rad/s)^2].
        dist_scale: divisor of d per axis before it is added (1, or the input constants when
            the rig added d in Omega^2 units) [-].
        hover_rad_s: hover speed [rad/s].
        om_rpm: controller-side rotor limits [rpm].
        step: (start_s, end_s, (4,) rotor-speed step [rpm]) or None.
        adrc_scale: factor from rad to the ADRC block's input unit [-].
    """

    law: str
    k: np.ndarray
    kd: np.ndarray
    difference: bool
    t_int: np.ndarray
    u_max: float
    inputs: np.ndarray
    dist_scale: np.ndarray
    hover_rad_s: float
    om_rpm: tuple[float, float]
    step: tuple[float, float, np.ndarray] | None
    adrc_scale: float

    @classmethod
    def of(cls, desc: dict) -> ChainSettings:
        """The settings of a manifest entry that `supported` accepts."""
        c = desc["controller"]
        name = c["name"]
        law = "pid" if name in ("pid", "pid-dobc") else "adrc" if name == "adrc" else "state"
        k = np.zeros((3, 4))
        for i, a in enumerate(AXES):
            if law == "pid":
                k[i, :3] = (c.get(f"{a}_kp", 0.0), c.get(f"{a}_kd", 0.0), c.get(f"{a}_ki", 0.0))
            elif law == "state":
                g = c.get(f"gains_{a}", [])
                k[i, :len(g)] = g
        dist = desc.get("disturbance") or {}
        kd = np.zeros((3, 4))
        if dist.get("type") == "game":
            set_b = None
            for i, a in enumerate(AXES[:2]):
                g = c.get(f"disturbance_gains_{a}")
                if g is None:
                    set_b = set_b if set_b is not None else set_b_disturbance_gains()
                    g = set_b[a]
                kd[i, :len(g)] = g
        t0 = float(c.get("integrator_enable_s", 0.0) or 0.0)
        t_int = np.array([t0, t0, float(c.get("yaw_integrator_enable_s", t0) or t0)])
        if _says(c, "pitch_gated"):
            t_int[1] = DIST_GATE_S
        omega2 = bool(c.get("gains_unit"))
        a3, b3, c2 = (AUTHORS_CONSTANTS[n] for n in ("A3", "B3", "C2"))
        inputs = np.ones(3) if omega2 else np.array([b3 if _says(c, "roll_by_b3") else a3, b3, c2])
        dist_scale = np.array([a3, b3, c2]) if dist.get("unit") == "(rad/s)^2" else np.ones(3)
        step = None
        if dist.get("type") == "rotor-speed step":
            per = RPM_PER_RAD_S if dist["unit"] == "rad/s" else 1.0
            step = (float(dist["start_s"]), float(dist["end_s"]), np.asarray(dist["values"], dtype=float) * per)
        lo = c.get("omega_saturation_rpm", list(ESC_RPM))
        return cls(law=law, k=k, kd=kd, difference=law == "pid" and _says(c, "difference"), t_int=t_int,
                   u_max=math.inf if omega2 else float(c.get("u_saturation", math.inf) or math.inf),
                   inputs=inputs, dist_scale=dist_scale,
                   hover_rad_s=float(c["hover_rpm"]) * RAD_S_PER_RPM, om_rpm=(float(lo[0]), float(lo[1])), step=step,
                   adrc_scale=180.0 / math.pi if _says(c, "degrees") else 1.0)


class RigChain:
    """Commander for twin.loop.simulate reproducing the rig's chain.

    Args:
        desc: the log's manifest entry (controller, disturbance and reference tables).
        period_s: controller period [s] (the log's row spacing).
        motors_on_s: when the commands reach the ESCs [s].
    """

    def __init__(self, desc: dict, period_s: float, motors_on_s: float) -> None:
        self.s = ChainSettings.of(desc)
        c = desc["controller"]
        self.period_s = period_s
        self.motors_on_s = motors_on_s
        self.free = np.array([a in desc.get("free", []) for a in AXES])
        self.adrc: AdrcBlock | None = None
        if self.s.law == "adrc":
            self.adrc = AdrcBlock(float(c["omega_c"]), float(c["omega_o"]), float(c["b0"]),
                                  float(c.get("Ts", period_s)), self.s.u_max)
        self.reset()

    def reset(self) -> None:
        """Zero the integrators, the derivative's memory and the ADRC observer."""
        self.z = np.zeros(3)
        self.zr = np.zeros(3)
        self.zd = np.zeros(3)
        self.zdr = np.zeros(3)
        self.e_prev: np.ndarray | None = None
        self.d = np.zeros(3)  # the disturbance player's last output [rad/s^2, or Omega^2 units per dist_scale]
        if self.adrc is not None:
            self.adrc.reset()

    def command(self, k: int, y: np.ndarray, ref: np.ndarray):
        """Rotor commands [rpm] and the acceleration commands u [rad/s^2] (for the record)."""
        s = self.s
        t = k * self.period_s
        e = ref - y[:3]
        edot = -y[3:]
        d_term = edot
        if s.difference:
            d_term = np.zeros(3) if self.e_prev is None else (e - self.e_prev) / self.period_s
        self.e_prev = e
        if self.adrc is not None:
            u = self.adrc.step(y[:3] * s.adrc_scale, ref * s.adrc_scale)
        else:
            kk = s.k
            u = kk[:, 0] * e + kk[:, 1] * d_term + kk[:, 2] * self.z + kk[:, 3] * self.zr
        kd = s.kd
        d = self.d = (kd[:, 0] * e + kd[:, 1] * edot + kd[:, 2] * self.zd + kd[:, 3] * self.zdr) / s.dist_scale
        u = u + d if self.adrc is not None else np.clip(u + d, -s.u_max, s.u_max)
        u = np.where(self.free, u, 0.0)
        on = t > s.t_int
        self.z += self.period_s * e * on
        self.zr += self.period_s * edot * on
        on_d = t > DIST_GATE_S
        self.zd = np.maximum(self.zd + self.period_s * e * on_d, DIST_INT_E_MIN)
        self.zdr += self.period_s * edot * on_d
        lo = max(s.om_rpm[0], ESC_RPM[0])
        if t < self.motors_on_s:
            return np.full(4, lo), np.zeros(3)
        u1, u2, u3 = u / s.inputs
        u4 = 4.0 * s.hover_rad_s**2
        om2 = np.array([(u4 + u3 + 2 * u2) / 4, (u4 - u3 + 2 * u1) / 4, (u4 + u3 - 2 * u2) / 4, (u4 - u3 - 2 * u1) / 4])
        om = np.clip(np.sqrt(np.maximum(om2, 0.0)) * RPM_PER_RAD_S, *s.om_rpm)
        if s.step is not None and s.step[0] < t < s.step[1]:
            om = om + s.step[2]
        return np.clip(om, *ESC_RPM), u


def reference_rad(desc: dict, t_s: np.ndarray) -> np.ndarray:
    """The log's set-points (n, 3) [rad] from its [log.reference] table (zero, constant, square)."""
    ref = desc.get("reference", {"type": "zero"})
    out = np.zeros((len(t_s), 3))
    if ref.get("type") in (None, "zero"):
        return out
    scale = math.pi / 180.0 if ref.get("unit", "deg") == "deg" else 1.0
    amp = ref.get("amplitude", 0.0)
    axes = ref.get("axes", list(AXES))
    amps = amp if isinstance(amp, list) else [amp] * len(axes)
    for a, v in zip(axes, amps):
        i = AXES.index(a)
        if ref["type"] == "constant":
            out[:, i] = v * scale
        elif ref["type"] == "square":
            tau = t_s - float(ref.get("start_s", 0.0))
            phase = np.floor(2.0 * float(ref["frequency_hz"]) * np.maximum(tau, 0.0))
            out[:, i] = np.where(phase % 2 == 0, 1.0, -1.0) * (tau >= 0) * v * scale
    return out
