"""The rig's own controller chain (rig-data README, "Controller chain on the rig"), so that
a closed-loop rig log can be re-run on the twin with the gains that ran on the rig.

Per axis, e = set-point - angle [rad] and e_dot = -Euler rate [rad/s] (the UM7 streams
Euler-angle rates); u [rad/s^2] = K . (e, e_dot, int e, int e_dot) for the state-feedback
designs (lqir-dg, lqir, lqr: `gains_<axis>` on `state_order`) or kp e + ki int e + kd e_dot
(pid); integrators switch on at `integrator_enable_s` (yaw: `yaw_integrator_enable_s`);
u is saturated at +-`u_saturation`, divided by the authors' input constants
(A3, B3, C2) into Omega^2 units and split as
Omega1^2 = (U4 + U3 + 2 U2) / 4, Omega3^2 = (U4 + U3 - 2 U2) / 4,
Omega2^2 = (U4 - U3 + 2 U1) / 4, Omega4^2 = (U4 - U3 - 2 U1) / 4, U4 = 4 hover^2
(negative -> 0); before the motors start every rotor gets the same speed (no torque).
A game-disturbance run (`[log.disturbance] type = "game"`) adds the disturbance player's
d = K_d . (e, e_dot, int e, int e_dot) with the controller table's
`disturbance_gains_<axis>` to u before the saturation, as the rig's model LQIDG.slx did.
With the rig's signs (u and d both on the same x_a) d adds to the control: the rig's
"worst-case" disturbance raised its loop gain by R/R_d (K_d = K R / R_d) instead of
opposing the control as the game's saddle point d* = +K_d x against u* = -K x does.
Deviations the manifest describes only in prose (a 1/2 factor, roll scaled by 1/B3,
disturbances in Omega^2 units, ADRC on degrees) are not reproduced; game disturbances
without described gains (logged only, or "set-B" gains not in the manifest) and ADRC/DOBC
runs are refused by `supported`.
"""

from __future__ import annotations

import math

import numpy as np

from quad3dof.identification.params import AUTHORS_CONSTANTS
from quad3dof.twin.model import AXES
from quad3dof.twin.units import RAD_S_PER_RPM, RPM_PER_RAD_S

SUPPORTED = ("lqir-dg", "lqir", "lqr", "pid")
STATE = ("e", "e_dot", "int_e", "int_e_dot")


def supported(desc: dict | None) -> str | None:
    """None when the log's chain can be re-run, else the reason it cannot."""
    if not desc or "controller" not in desc:
        return "no [log.controller] description"
    c = desc["controller"]
    if c.get("name") not in SUPPORTED:
        return f"controller {c.get('name')!r} is not re-run (supported: {', '.join(SUPPORTED)})"
    if c.get("state_order") and list(c["state_order"]) != list(STATE[: len(c["state_order"])]):
        return "a MIMO state order"
    if "disturbance" in desc:
        kind = desc["disturbance"].get("type")
        gains = [f"disturbance_gains_{a}" in c for a in desc.get("free", []) if a != "yaw"]
        if kind != "game" or not gains or not all(gains):
            return (f"its {kind} disturbance is not replayed (only a game disturbance with "
                    "disturbance_gains_<axis> in [log.controller] is)")
    if c.get("gains_unit"):
        return "gains in Omega^2 units (early PID runs)"
    axes = [a for a in desc.get("free", []) if a != "yaw"]
    for a in axes:
        if c.get("name") == "pid":
            if f"{a}_kp" not in c:
                return f"no {a}_kp"
        elif f"gains_{a}" not in c:
            return f"no gains_{a}"
    if "hover_rpm" not in c:
        return "no hover_rpm"
    return None


class RigChain:
    """Commander for twin.loop.simulate reproducing the rig's chain.

    Args:
        desc: the log's manifest entry (controller and reference tables).
        period_s: controller period [s] (the log's row spacing).
        motors_on_s: when the commands reach the ESCs [s].
    """

    def __init__(self, desc: dict, period_s: float, motors_on_s: float) -> None:
        c = desc["controller"]
        self.c = c
        self.period_s = period_s
        self.motors_on_s = motors_on_s
        self.name = c["name"]
        self.free = [a in desc.get("free", []) for a in AXES]
        self.k = np.zeros((3, 4))
        for i, a in enumerate(AXES):
            if self.name == "pid":
                self.k[i, :3] = (c.get(f"{a}_kp", 0.0), c.get(f"{a}_kd", 0.0), c.get(f"{a}_ki", 0.0))
            else:
                g = c.get(f"gains_{a}", [])
                self.k[i, :len(g)] = g
        self.kd = np.zeros((3, 4))  # the game disturbance player's gains (zero: no disturbance)
        if (desc.get("disturbance") or {}).get("type") == "game":
            for i, a in enumerate(AXES):
                g = c.get(f"disturbance_gains_{a}", [])
                self.kd[i, :len(g)] = g
        self.k_total = self.k + self.kd  # what the rig's u = K x_a + d applied
        self.u_max = float(c.get("u_saturation", math.inf) or math.inf)
        self.t_int = float(c.get("integrator_enable_s", 0.0) or 0.0)
        self.t_int_yaw = float(c.get("yaw_integrator_enable_s", self.t_int) or self.t_int)
        self.hover = float(c["hover_rpm"]) * RAD_S_PER_RPM
        lo = c.get("omega_saturation_rpm", [1300, 6000])
        self.om_lo, self.om_hi = float(lo[0]), float(lo[1])
        self.inputs = np.array([AUTHORS_CONSTANTS["A3"], AUTHORS_CONSTANTS["B3"], AUTHORS_CONSTANTS["C2"]])
        self.z = np.zeros(3)
        self.zr = np.zeros(3)
        self.k_tick = 0

    def reset(self) -> None:
        """Zero the integrators."""
        self.z[:] = 0.0
        self.zr[:] = 0.0

    def command(self, k: int, y: np.ndarray, ref: np.ndarray):
        """Rotor commands [rpm] and the acceleration commands (as 'torques' for the record)."""
        t = k * self.period_s
        e = ref - y[:3]
        edot = -y[3:]
        kk = self.k_total
        u = kk[:, 0] * e + kk[:, 1] * edot + kk[:, 2] * self.z + kk[:, 3] * self.zr
        u = np.where(self.free, np.clip(u, -self.u_max, self.u_max), 0.0)
        on = np.array([t > self.t_int, t > self.t_int, t > self.t_int_yaw])
        self.z += self.period_s * e * on
        self.zr += self.period_s * edot * on
        if t < self.motors_on_s:
            return np.full(4, self.om_lo), np.zeros(3)
        u1, u2, u3 = u / self.inputs
        u4 = 4.0 * self.hover**2
        om2 = np.array([(u4 + u3 + 2 * u2) / 4, (u4 - u3 + 2 * u1) / 4, (u4 + u3 - 2 * u2) / 4, (u4 - u3 - 2 * u1) / 4])
        om = np.sqrt(np.maximum(om2, 0.0)) * RPM_PER_RAD_S
        return np.clip(om, self.om_lo, self.om_hi), u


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
