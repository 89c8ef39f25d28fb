"""A closed-loop rig log's own chain, exported and run in the loop (`compare --impl sil|pil`).

`control.rig_chain.RigChain` reads a log's chain from its manifest entry (gains,
limits, hover speed, input constants, integrator gates); this module turns the settings it
holds into an exported `Chain` (`chain.from_rig`: the same code generator and float32
reference as `export`) and wraps the compiled chain as the re-run's commander (`cli` hands it to
`identification.compare` through its `commander_factory` hook).

Expressible: the rig's per-axis state feedback (lqr, lqir, lqir-dg with constant gains) and
its PIDs whose derivative is the measured rate (u = kp e + kd e_dot + ki int e is state
feedback on (e, e_dot, int e)), with the rig's limit, its missing anti-windup, its
per-axis integrator gates, the Omega^2 allocation, the clip and the rpm -> duty map.  Refused,
each with its reason: the Simulink ADRC block, a PID on a Derivative block, a game
disturbance player, a rotor-speed step disturbance, controller-side and ESC ranges that do
not overlap.  Before the motors start the commander sends every rotor the idle speed as the
rig did (the sketch's ESC starter); the exported step runs from the first tick all the same,
so that its integrators see what the rig's saw.
"""

from __future__ import annotations

import math
import numpy as np

from quad3dof.control.rig_chain import ChainSettings, RigChain
from quad3dof.embedded import chain as chainlib
from quad3dof.embedded.commander import compiled
from quad3dof.embedded.pil import PilCommander
from quad3dof.embedded.reference import StepOutput
from quad3dof.embedded.sil import SilCommander
from quad3dof.core.errors import InputError


def refusal(s: ChainSettings, esc_rpm: tuple[float, float]) -> str | None:
    """None when the settings have an exported form, else why not (every reason, "; " between)."""
    why = []
    if s.law == "adrc":
        why.append("the rig's ADRC is Simulink's discrete block (a 3-state observer on the angle, in degrees); the "
                   "exported ADRC observes the rate with a 2-state ESO")
    elif s.law not in ("state", "pid"):
        why.append(f"its control law {s.law!r} has no exported form")
    if s.difference:
        why.append("its PID differentiates e with a Simulink Derivative block; the exported chain feeds back the "
                   "measured rate")
    if np.any(np.asarray(s.kd) != 0.0):
        why.append("a game disturbance player runs beside its controller (the exported chain carries the "
                   "controller only)")
    if s.step is not None:
        why.append("a rotor-speed step disturbance between the controller's and the ESC's limits (the chain has none)")
    if not max(s.om_rpm[0], esc_rpm[0]) < min(s.om_rpm[1], esc_rpm[1]):
        why.append(f"its rotor limits {s.om_rpm} and the ESC's {esc_rpm} do not overlap")
    return "; ".join(why) or None


def enable_ticks(t_int_s, period_s: float) -> list[int]:
    """Per axis the first tick k the rig integrates at: the first with k T > t_int (rig_chain's gate)."""
    out = []
    for t in np.asarray(t_int_s, dtype=float).tolist():
        n = max(0, int(math.floor(t / period_s)))
        while n > 0 and (n - 1) * period_s > t:
            n -= 1
        while not n * period_s > t:
            n += 1
        out.append(n)
    return out


def chain_of(name: str, rig: RigChain, esc_rpm: tuple[float, float], source: tuple[str, ...]) -> chainlib.Chain:
    """The exported chain of a rig chain that `refusal` accepts."""
    s = rig.s
    why = refusal(s, esc_rpm)
    if why is not None:
        raise InputError("rig chain", "a chain with an exported form", why)
    k = np.where(np.asarray(rig.free, dtype=bool)[:, None], np.asarray(s.k, dtype=float), 0.0)
    rng = (max(s.om_rpm[0], esc_rpm[0]), min(s.om_rpm[1], esc_rpm[1]))
    hover_rpm = s.hover_rad_s * chainlib.RPM_PER_RAD_S
    return chainlib.from_rig(name, k, enable_ticks(s.t_int, rig.period_s), float(s.u_max), s.inputs, hover_rpm,
                             rng, rig.period_s, source)


class RigLogCommander:
    """A rig log's exported chain as the re-run's commander (twin.loop.Commander).

    Args:
        inner: the compiled chain (SilCommander or PilCommander).
        inputs: the chain's divisors into Omega^2 units (3,), to report u [rad/s^2] as the rig chain does.
        period_s: controller period [s].
        motors_on_s: when the commands reach the ESCs [s] (idle speed before).
    """

    def __init__(self, inner: SilCommander | PilCommander, inputs, period_s: float, motors_on_s: float) -> None:
        self.inner = inner
        self.chain = inner.chain
        self.impl = inner.impl
        self.inputs = np.asarray(inputs, dtype=float)
        self.period_s = period_s
        self.motors_on_s = motors_on_s
        self.idle_rpm = self.chain.value("RPM_MIN")

    def reset(self) -> None:
        """quad3dof_reset."""
        self.inner.reset()

    def step(self, y, ref) -> StepOutput:
        """One quad3dof_step."""
        return self.inner.step(y, ref)

    def command(self, k: int, y: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotor commands after the chain's clip [rpm] and u [rad/s^2] (the rig chain's record)."""
        return self.sent(k, self.inner.step(y, ref))

    def sent(self, k: int, out: StepOutput) -> tuple[np.ndarray, np.ndarray]:
        """What tick k sends of the chain's step: the clipped commands, or the idle speed before the motors start."""
        if k * self.period_s < self.motors_on_s:
            return np.full(4, self.idle_rpm), np.zeros(3)
        return out.rpm.astype(float), out.torque_nm.astype(float) * self.inputs

    def figures(self) -> dict:
        """The compiled chain's figures (`run --impl`'s `embedded` object)."""
        return self.inner.figures()

    def close(self) -> None:
        """Stop the PIL harness (nothing for SIL)."""
        close = getattr(self.inner, "close", None)
        if close is not None:
            close()


class Factory:
    """`identification.compare.closed_loop_runs`' commander_factory: per log the compiled chain,
    or the reason it has none.

    Args:
        impl: "sil" or "pil".
        esc_rpm: the ESC path's rpm range (control.rig_chain.ESC_RPM) [rpm].
        source: lines for the generated header (the command).

    Attributes:
        made: (log path, commander) per log re-run through its exported chain.
        refused: (log path, reason) per log whose chain has no exported form.
    """

    def __init__(self, impl: str, esc_rpm: tuple[float, float], source: tuple[str, ...] = ()) -> None:
        if impl not in ("sil", "pil"):
            raise InputError("impl", "sil or pil", impl)
        self.impl, self.esc_rpm, self.source = impl, (float(esc_rpm[0]), float(esc_rpm[1])), tuple(source)
        self.made: list[tuple[str, RigLogCommander]] = []
        self.refused: list[tuple[str, str]] = []

    def __call__(self, log, rig: RigChain) -> RigLogCommander | str:
        why = refusal(rig.s, self.esc_rpm)
        if why is not None:
            self.refused.append((log.source, why))
            return why
        name = str(((log.description or {}).get("controller") or {}).get("name", "rig"))
        ch = chain_of(name, rig, self.esc_rpm, self.source + (f"log {log.source} ([log.controller] of its manifest)",))
        inner = compiled(self.impl, ch)
        assert isinstance(inner, (SilCommander, PilCommander)), "compare re-runs logs with sil or pil"
        cmd = RigLogCommander(inner, rig.s.inputs, rig.period_s, rig.motors_on_s)
        self.made.append((log.source, cmd))
        return cmd

    def figures(self) -> dict[str, dict]:
        """Per re-run log its `embedded` figures."""
        return {path: cmd.figures() for path, cmd in self.made}

    def close(self) -> None:
        """Stop every PIL harness."""
        for _, cmd in self.made:
            cmd.close()
