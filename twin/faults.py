"""Fault injection: faults as data, compiled once into per-tick arrays and run as loop hooks.

A fault is a named kind with a window [start_s, start_s + duration_s) and a severity whose
meaning and unit depend on the kind (`KINDS`).  `compile_faults` turns a plan's faults into
a `FaultSchedule` (per-tick masks and arrays, plus model edits at the window edges);
`FaultHooks.compile` wraps it in the hooks `twin.loop.simulate` calls at its three stages
(`AhrsFaults`, `CommandFaults`, `ModelEvents`; None at a stage no fault acts on); `effects`
then checks, for every fault, that it changed the signal or the model it acts on during its
window.  A fault that changes nothing (a window
past the run, a frozen AHRS on a rig at rest without noise, a saturation that never binds,
extra friction on a frictionless joint) is an error, `IneffectiveFault`, not a silent pass.

Where each kind acts (the loop's order per tick):

- AHRS stage (the sample the controller gets): ahrs-noise-burst, gyro-bias, gyro-scale are
  added to the sample; ahrs-frozen, ahrs-slow, ahrs-dropout, ahrs-corrupt repeat the previous output
  (on the sensor's wire, `FaultSchedule.wire`: dropout and slow send no packet, corrupt sends one
  whose bytes are damaged, so that its checksum fails);
  ahrs-nan replaces one channel by NaN, +-Inf or 1e6.  The loop's sample guard rejects any
  non-finite or out-of-range sample (angles beyond +-pi, rates beyond the UM7 gyro's
  +-2000 deg/s) and hands the controller the last good sample; rejections are recorded.
- command stage (between the commander and the motors): latency and jitter delay the
  commands, rotor-saturation clips them to a tighter range, rotor-stuck replaces one rotor's
  command by a fixed speed.
- physics: rotor-thrust-loss scales a thrust actuator's gain (thrust and drag torque, as a
  damaged propeller), torque-pulse adds a body torque, friction-change scales the gimbal
  joints' Coulomb friction, added-mass puts a point mass on an arm (mass, CG and inertia of
  the body change; `mj_setConst` recomputes the derived constants).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import mujoco
import numpy as np

from quad3dof.core.errors import InputError, UnknownKey
from quad3dof.twin.faultkinds import (ADDED_MASS_ARM_M, BURST_RATE_PER_ANGLE, KIND_NAMES, KINDS,  # noqa: F401
                                      KindInfo)
from quad3dof.twin.model import AXES, Rig
from quad3dof.twin.units import DEG_PER_RAD, rpm_to_rad_s

#: AHRS sample guard: largest plausible |rate| [rad/s] (UM7 gyro full scale, 2000 deg/s).
RATE_RANGE_RAD_S = 2000.0 / DEG_PER_RAD
#: the values ahrs-nan writes into a channel, in turn.
GARBAGE_VALUES = (math.nan, math.inf, -math.inf, 1e6)

_AHRS_HOLD_KINDS = ("ahrs-frozen", "ahrs-dropout", "ahrs-slow", "ahrs-corrupt")
#: the sensor's packet at a tick, on the wire (`FaultSchedule.wire`)
WIRE_PACKET, WIRE_SILENT, WIRE_CORRUPT = 0, 1, 2


@dataclasses.dataclass(frozen=True)
class Fault:
    """One fault.

    Attributes:
        kind: one of KIND_NAMES.
        start_s: window start [s] (inclusive).
        duration_s: window length [s]; the window is [start_s, start_s + duration_s).
        severity: magnitude, meaning and unit per kind (KINDS[kind].severity).
        rotor: target rotor 1..4 (conventions.md numbering) for rotor kinds.
        axis: target axis (roll, pitch, yaw) for axis kinds.
        name: label for reports (default: the kind).
    """

    kind: str
    start_s: float
    duration_s: float
    severity: float = 1.0
    rotor: int | None = None
    axis: str | None = None
    name: str = ""

    def __post_init__(self) -> None:
        where = f"fault {self.name or self.kind}"
        if self.kind not in KINDS:
            raise InputError(f"{where}: kind", f"one of {', '.join(KIND_NAMES)}", self.kind)
        info = KINDS[self.kind]
        for key in ("start_s", "duration_s", "severity"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"{where}: {key}", "a finite number", v)
            object.__setattr__(self, key, float(v))
        if self.start_s < 0:
            raise InputError(f"{where}: start_s", "a time >= 0 [s]", self.start_s)
        if not self.duration_s > 0 or not math.isfinite(self.start_s + self.duration_s):
            raise InputError(f"{where}: duration_s", "a duration > 0 [s] with a finite window end", self.duration_s)
        if not isinstance(self.name, str):
            raise InputError(f"{where}: name", "a string", self.name)
        if not self.name:
            object.__setattr__(self, "name", self.kind)
        self._check_target(where, info)
        s = self.severity
        if info.integer and s != round(s):
            raise InputError(f"{where}: severity", "a whole number of ticks", s)
        ok = {"rotor-thrust-loss": 0 < s <= 1, "rotor-stuck": s > 0, "rotor-saturation": s > 0,
              "latency": 1 <= s <= 1000, "jitter": 1 <= s <= 1000, "ahrs-noise-burst": s > 0, "ahrs-frozen": s == 1,
              "ahrs-dropout": 0 < s <= 1, "ahrs-corrupt": 0 < s <= 1, "ahrs-slow": 2 <= s <= 100000,
              "gyro-bias": s != 0, "gyro-scale": s > -1 and s != 0, "ahrs-nan": 0 < s <= 1, "torque-pulse": s != 0,
              "friction-change": s >= 0 and s != 1, "added-mass": s > 0}[self.kind]
        if not ok:
            raise InputError(f"{where}: severity", info.severity, s)

    def _check_target(self, where: str, info: KindInfo) -> None:
        wants = info.target.rstrip("?")
        for key in ("rotor", "axis"):
            v = getattr(self, key)
            if key != wants and v is not None:
                raise InputError(f"{where}: {key}", f"no {key} for kind {self.kind}", v)
        if wants == "rotor":
            v = self.rotor
            if v is None and not info.target.endswith("?"):
                raise InputError(f"{where}: rotor", "a rotor 1..4 (1 front, 2 left, 3 rear, 4 right)", "missing")
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 4):
                raise InputError(f"{where}: rotor", "a rotor 1..4 (1 front, 2 left, 3 rear, 4 right)", v)
        if wants == "axis":
            v = self.axis
            if v is None and not info.target.endswith("?"):
                raise InputError(f"{where}: axis", f"one of {', '.join(AXES)}", "missing")
            if v is not None and v not in AXES:
                raise InputError(f"{where}: axis", f"one of {', '.join(AXES)}", v)

    @property
    def end_s(self) -> float:
        """Window end [s] (exclusive)."""
        return self.start_s + self.duration_s

    def ticks(self, t_s: np.ndarray) -> np.ndarray:
        """Boolean mask of the ticks inside the window."""
        return (t_s >= self.start_s - 1e-9) & (t_s < self.end_s - 1e-9)

    def rotors(self) -> list[int]:
        """Zero-based rotor indices targeted."""
        return list(range(4)) if self.rotor is None else [self.rotor - 1]

    def axes(self) -> list[int]:
        """Zero-based axis indices targeted."""
        return list(range(3)) if self.axis is None else [AXES.index(self.axis)]


_FAULT_KEYS = {"kind", "name", "start_s", "duration_s", "severity", "rotor", "axis"}


def parse(src: str, tables) -> tuple[Fault, ...]:
    """Faults from the `[[fault]]` tables of a scenario file (strict keys and types)."""
    if not isinstance(tables, list):
        raise InputError(f"{src}: fault", "an array of tables ([[fault]])", tables)
    out = []
    for i, t in enumerate(tables):
        pre = f"{src}: fault[{i}]"
        if not isinstance(t, dict):
            raise InputError(pre, "a table ([[fault]])", t)
        for key in t:
            if key not in _FAULT_KEYS:
                raise UnknownKey(f"{pre}.{key}", key, _FAULT_KEYS)
        for key in ("kind", "start_s", "duration_s"):
            if key not in t:
                raise InputError(f"{pre}.{key}", "present (required)", "missing")
        for key in ("kind", "name", "axis"):
            if key in t and not isinstance(t[key], str):
                raise InputError(f"{pre}.{key}", "a string", t[key])
        if t["kind"] not in KINDS:
            raise InputError(f"{pre}.kind", f"one of {', '.join(KIND_NAMES)}", t["kind"])
        try:
            out.append(Fault(kind=t["kind"], start_s=t["start_s"], duration_s=t["duration_s"],
                             severity=t.get("severity", 1.0), rotor=t.get("rotor"), axis=t.get("axis"),
                             name=t.get("name", "")))
        except InputError as exc:
            raise InputError(f"{pre} ({exc.where})", exc.expected, exc.found) from None
    names = [f.name for f in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"{src}: fault", "distinct fault names (set name = ... on repeated kinds)", ", ".join(dup))
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class FaultEffect:
    """Whether one fault took effect, and the evidence.

    Attributes:
        name: the fault's name.
        kind: its kind.
        start_s: window start [s].
        end_s: window end [s].
        window_ticks: ticks of the run inside the window.
        effect_ticks: ticks at which the fault changed its signal (model faults: the ticks the
            model was changed, when the change can act).
        took_effect: effect_ticks > 0.
        evidence: one line: what changed and by how much.
    """

    name: str
    kind: str
    start_s: float
    end_s: float
    window_ticks: int
    effect_ticks: int
    took_effect: bool
    evidence: str

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class IneffectiveFault(InputError):
    """A fault that changed nothing during its window; carries the trajectory."""

    def __init__(self, effect: FaultEffect, trajectory) -> None:
        super().__init__(f"fault {effect.name} ({effect.kind}, {effect.start_s:g}-{effect.end_s:g} s)",
                         "a fault that changes the run during its window", f"no effect: {effect.evidence}")
        self.effect = effect
        self.trajectory = trajectory


@dataclasses.dataclass
class FaultSchedule:
    """Per-tick fault data for the loop; None where no fault of that stage exists.

    Attributes:
        noise_add: (n, 6) added to the AHRS noise (bursts, gyro bias) [rad, rad/s].
        rate_scale: (n, 3) s of gyro-scale per tick: the sample's rates gain s times the true rate.
        hold: (n,) the AHRS repeats its previous output at these ticks.
        wire: (n,) uint8, the sensor's packet at each tick as a commander that reads the wire sees it:
            WIRE_PACKET, WIRE_SILENT (ahrs-dropout, ahrs-slow: none sent) or WIRE_CORRUPT.
        garbage_chan: (n,) channel 0..5 replaced by garbage, -1 for none.
        garbage_val: (n,) the garbage value.
        delay: (n,) total command delay per tick [ticks] (plan delay plus latency/jitter).
        lo, hi: (n, 4) ESC range per tick [rpm].
        stuck: (n, 4) speed a rotor is held at [rpm], NaN where not stuck.
        torque_add: (n, 3) body torque of torque-pulse faults [N m].
        delay_base: the plan's computation delay [ticks].
        events: tick -> model edits applied at the top of that tick (window edges).
        per_fault: per fault, the arrays that `effects` needs.
    """

    n: int
    noise_add: np.ndarray | None = None
    rate_scale: np.ndarray | None = None
    hold: np.ndarray | None = None
    wire: np.ndarray | None = None
    garbage_chan: np.ndarray | None = None
    garbage_val: np.ndarray | None = None
    delay: np.ndarray | None = None
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    stuck: np.ndarray | None = None
    torque_add: np.ndarray | None = None
    delay_base: int = 0
    events: dict | None = None
    per_fault: list = dataclasses.field(default_factory=list)

    @property
    def ahrs(self) -> bool:
        """Any fault at the AHRS stage (the loop then runs the sample guard)."""
        return any(a is not None for a in (self.noise_add, self.rate_scale, self.hold, self.garbage_chan))

    @property
    def command(self) -> bool:
        """Any fault at the command stage."""
        return any(a is not None for a in (self.delay, self.lo, self.stuck))


def _rng(seed: int, index: int) -> np.random.Generator:
    """The fault's own stream, keyed by the run's seed and the fault's position in the list:
    adding a fault does not change the AHRS noise or the faults before it (those after it move
    one position and draw other numbers)."""
    return np.random.default_rng([seed, 0xFA17, index])


def _added_mass_inertial(inertial, mass_kg: float, pos_m: np.ndarray):
    """(mass, CG, principal inertia, its frame quaternion) of a body with a point mass added at pos_m
    (body frame); `inertial` is the same tuple before."""
    m0, c0, inertia0, iquat0 = inertial
    c0 = np.asarray(c0, dtype=float)
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, np.asarray(iquat0, dtype=float))
    rot = flat.reshape(3, 3)
    tensor = rot @ np.diag(inertia0) @ rot.T  # about c0, body axes
    m1 = m0 + mass_kg
    c1 = (m0 * c0 + mass_kg * pos_m) / m1

    def shift(m, r):
        return m * (float(r @ r) * np.eye(3) - np.outer(r, r))

    tensor = tensor + shift(m0, c0 - c1) + shift(mass_kg, pos_m - c1)
    vals, vecs = np.linalg.eigh(tensor)
    if np.linalg.det(vecs) < 0:
        vecs[:, 0] = -vecs[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, vecs.reshape(-1))
    return m1, c1, vals, quat


def compile_faults(faults, rig: Rig, model: mujoco.MjModel, t_s: np.ndarray, seed: int, delay_ticks: int,
                   hover_rpm: float) -> FaultSchedule:
    """Per-tick arrays and model edits of a plan's faults.

    Args:
        faults: the plan's faults.
        rig: the rig (rotor constants, indices).
        model: the model the run steps (a copy of rig.model when faults edit it).
        t_s: tick times (n,) [s].
        seed: the plan's seed (each fault draws from its own stream of it).
        delay_ticks: the plan's computation delay.
        hover_rpm: centre of the rotor-saturation range [rpm].

    Raises:
        InputError: a fault that does not fit this rig (stuck speed outside the ESC range,
            friction on a locked axis).
    """
    n = len(t_s)
    sch = FaultSchedule(n, delay_base=delay_ticks)
    lo0, hi0 = rig.rotors.omega_min_rpm, rig.rotors.omega_max_rpm
    edits: list[tuple] = []  # (k0, k1, what, target, value) of the model edits
    for i, f in enumerate(faults):
        mask = f.ticks(t_s)
        idx = np.flatnonzero(mask)
        k0 = int(idx[0]) if idx.size else None
        k1 = int(idx[-1]) + 1 if idx.size else None
        info: dict = {"mask": mask}
        s = f.severity
        where = f"fault {f.name} ({f.kind})"
        if f.kind in ("ahrs-noise-burst", "gyro-bias"):
            add = np.zeros((n, 6))
            if f.kind == "ahrs-noise-burst":
                rng = _rng(seed, i)
                add[:, :3] = rng.standard_normal((n, 3)) * (s / DEG_PER_RAD)
                add[:, 3:] = rng.standard_normal((n, 3)) * (BURST_RATE_PER_ANGLE * s / DEG_PER_RAD)
            else:
                for a in f.axes():
                    add[:, 3 + a] = s / DEG_PER_RAD
            add[~mask] = 0.0
            sch.noise_add = add if sch.noise_add is None else sch.noise_add + add
            info["add"] = add
        elif f.kind == "gyro-scale":
            sc = np.zeros((n, 3))
            sc[np.ix_(mask, f.axes())] = s
            sch.rate_scale = sc if sch.rate_scale is None else sch.rate_scale + sc
        elif f.kind in _AHRS_HOLD_KINDS:
            hold = np.zeros(n, dtype=bool)
            if idx.size:
                if f.kind == "ahrs-frozen":
                    hold[idx[1:]] = True
                elif f.kind == "ahrs-slow":
                    hold[idx[(idx - idx[0]) % int(s) != 0]] = True  # idx[0] is k0
                else:
                    hold[idx[_rng(seed, i).random(idx.size) < s]] = True
            sch.hold = hold if sch.hold is None else sch.hold | hold
            info["hold"] = hold
            if f.kind != "ahrs-frozen":
                if sch.wire is None:
                    sch.wire = np.zeros(n, dtype=np.uint8)
                if f.kind == "ahrs-corrupt":  # a packet no other fault silenced arrives damaged
                    sch.wire[hold & (sch.wire == WIRE_PACKET)] = WIRE_CORRUPT
                else:
                    sch.wire[hold] = WIRE_SILENT
        elif f.kind == "ahrs-nan":
            if sch.garbage_chan is None or sch.garbage_val is None:  # (always set together)
                sch.garbage_chan = np.full(n, -1, dtype=np.int64)
                sch.garbage_val = np.zeros(n)
            rng = _rng(seed, i)
            pick = idx[rng.random(idx.size) < s] if s < 1 else idx
            chans = rng.integers(0, 6, pick.size)
            sch.garbage_chan[pick] = chans
            sch.garbage_val[pick] = np.array(GARBAGE_VALUES)[np.arange(pick.size) % len(GARBAGE_VALUES)]
            g = np.zeros(n, dtype=bool)
            g[pick] = True
            info["garbage"] = g
        elif f.kind in ("latency", "jitter"):
            if sch.delay is None:
                sch.delay = np.full(n, delay_ticks, dtype=np.int64)
            extra = np.zeros(n, dtype=np.int64)
            extra[mask] = int(s) if f.kind == "latency" else _rng(seed, i).integers(0, int(s) + 1, idx.size)
            sch.delay += extra
        elif f.kind == "rotor-saturation":
            if sch.lo is None or sch.hi is None:  # (always set together)
                sch.lo, sch.hi = np.full((n, 4), lo0), np.full((n, 4), hi0)
            lo_f, hi_f = max(lo0, hover_rpm - s), min(hi0, hover_rpm + s)
            for r in f.rotors():
                sch.lo[mask, r] = np.maximum(sch.lo[mask, r], lo_f)
                sch.hi[mask, r] = np.minimum(sch.hi[mask, r], hi_f)
            info["range"] = (lo_f, hi_f)
        elif f.kind == "torque-pulse":
            tq = np.zeros((n, 3))
            tq[mask, AXES.index(f.axis)] = s
            sch.torque_add = tq if sch.torque_add is None else sch.torque_add + tq
        elif f.kind == "rotor-stuck":
            if not lo0 <= s <= hi0:
                raise InputError(f"{where}: severity", f"a speed inside the ESC range [{lo0:g}, {hi0:g}] rpm", s)
            if sch.stuck is None:
                sch.stuck = np.full((n, 4), np.nan)
            sch.stuck[mask, f.rotor - 1] = s
        elif f.kind in ("rotor-thrust-loss", "friction-change", "added-mass") and idx.size:
            if f.kind == "rotor-thrust-loss":
                act = rig.thrust_act[f.rotor - 1]
                g0 = float(model.actuator_gainprm[act, 0])
                info["gain"] = (g0, g0 * (1 - s))
                edits.append((k0, k1, "gain", act, 1 - s))
                # the propeller's drag torque goes with its thrust (one aerodynamic loss)
                edits.append((k0, k1, "gain", rig.drag_act[f.rotor - 1], 1 - s))
            elif f.kind == "friction-change":
                dofs = []
                for a in f.axes():
                    if rig.dof_adr[a] < 0:
                        if f.axis is not None:
                            raise InputError(f"{where}: axis", f"a free axis of this variant ({', '.join(rig.free)})",
                                             f.axis)
                        continue
                    dofs.append(rig.dof_adr[a])
                fl0 = np.array(model.dof_frictionloss[dofs], dtype=float)
                info["friction"] = (fl0, fl0 * s)
                edits.append((k0, k1, "friction", dofs, s))
            else:
                rb = model.body_pos[model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                                        f"rotor{f.rotor}")]]
                arm = np.array([rb[0], rb[1], 0.0])
                pos = arm / np.linalg.norm(arm) * ADDED_MASS_ARM_M
                info["mass"] = (float(model.body_mass[rig.quad_body]), float(model.body_mass[rig.quad_body]) + s, pos)
                edits.append((k0, k1, "mass", pos, s))
        sch.per_fault.append(info)
    sch.events = _model_events(model, rig.quad_body, edits, n) if edits else None
    return sch


def _model_events(model: mujoco.MjModel, body: int, edits: list, n: int) -> dict:
    """At every window edge, set the edited model values from the built ones and the faults active
    from that tick on: thrust gains and friction multiply, added masses add (so windows may overlap)."""
    gain0 = model.actuator_gainprm[:, 0].copy()
    friction0 = model.dof_frictionloss.copy()
    inertial0 = (float(model.body_mass[body]), np.array(model.body_ipos[body]), np.array(model.body_inertia[body]),
                 np.array(model.body_iquat[body]))
    masses = any(e[2] == "mass" for e in edits)
    scratch = mujoco.MjData(model) if masses else None
    events = {}
    for b in sorted({k for e in edits for k in e[:2] if k < n}):
        gain, friction, inertial = gain0.copy(), friction0.copy(), inertial0
        for k0, k1, what, target, value in edits:
            if not k0 <= b < k1:
                continue
            if what == "gain":
                gain[target] *= value
            elif what == "friction":
                friction[target] *= value
            else:
                inertial = _added_mass_inertial(inertial, value, target)

        def apply(m, gain=gain, friction=friction, inertial=inertial):
            m.actuator_gainprm[:, 0] = gain
            m.dof_frictionloss[:] = friction
            if masses:
                m.body_mass[body], m.body_ipos[body], m.body_inertia[body], m.body_iquat[body] = inertial
                mujoco.mj_setConst(m, scratch)

        events[b] = [apply]
    return events


def needs_model_copy(faults) -> bool:
    """Faults that edit the model (the loop then steps a copy, the rig's model stays as built)."""
    return any(f.kind in ("rotor-thrust-loss", "friction-change", "added-mass") for f in faults)


def effects(faults, sch: FaultSchedule, t_s, state, raw, measured, rejected, req, dly, sent,
            n_done: int, rotors) -> tuple[FaultEffect, ...]:
    """For every fault, whether it changed its signal or the model during its window (ticks < n_done).

    Args:
        raw: AHRS output before AHRS faults (n, 6), or None.
        measured: what the controller got (n, 6).
        rejected: samples the guard rejected (n,), or None.
        req: rotor commands before command faults (n, 4), or None.
        dly: the same after the delay (n, 4), or None.
        sent: rotor commands sent (n, 4).
        n_done: ticks run (less than n when the run diverged).
        rotors: the rig's rotor constants (`twin.model.RotorConstants`: the thrust curve), for
            the thrust-loss evidence.
    """
    out = []
    for f, info in zip(faults, sch.per_fault):
        mask = info["mask"].copy()
        mask[n_done:] = False
        win = int(mask.sum())
        k = np.flatnonzero(mask)
        eff, ev = 0, ""
        if win == 0:
            ev = f"no tick of the run (0 to {t_s[n_done - 1] if n_done else 0:g} s) is inside the window"
        elif f.kind in ("ahrs-noise-burst", "gyro-bias"):
            add = info["add"][k]
            eff = int(np.count_nonzero(np.any(add != 0, axis=1)))
            ev = f"AHRS sample offset by up to {np.abs(add).max() * DEG_PER_RAD:.4g} deg or deg/s"
        elif f.kind == "gyro-scale":
            d = np.abs(f.severity * state[np.ix_(k, [3 + a for a in f.axes()])])
            eff = int(np.count_nonzero(np.any(d > 0, axis=1)))
            ev = f"rates read {1 + f.severity:g} x true; offset up to {d.max() * DEG_PER_RAD:.4g} deg/s"
        elif f.kind in _AHRS_HOLD_KINDS:
            h = info["hold"] & mask
            if rejected is not None:
                h &= ~rejected
            hk = np.flatnonzero(h)
            diff = np.abs(measured[hk] - raw[hk]) if hk.size else np.zeros((1, 6))
            eff = int(np.count_nonzero(np.any(diff > 0, axis=1)))
            ev = (f"{hk.size} stale samples, {eff} differ from the fresh sample, by up to "
                  f"{diff[:, :3].max() * DEG_PER_RAD:.4g} deg, {diff[:, 3:].max() * DEG_PER_RAD:.4g} deg/s")
        elif f.kind == "ahrs-nan":
            g = info["garbage"] & mask
            eff = int(np.count_nonzero(g & rejected)) if rejected is not None else 0
            ev = f"{int(g.sum())} garbage samples, {eff} rejected by the guard (the last good sample held)"
        elif f.kind in ("latency", "jitter"):
            assert sch.delay is not None  # compile_faults set it for this fault
            j = k - sch.delay_base
            ok = j >= 0
            diff = np.abs(dly[k[ok]] - req[j[ok]]) if ok.any() else np.zeros((1, 4))
            eff = int(np.count_nonzero(np.any(diff > 0, axis=1)))
            ev = f"delay up to {int(sch.delay[k].max())} ticks; commands differ from the undelayed ones by up to " \
                 f"{diff.max():.4g} rpm"
        elif f.kind == "rotor-saturation":
            lo_f, hi_f = info["range"]
            d = dly[np.ix_(k, f.rotors())]
            over = np.maximum(d - hi_f, lo_f - d)
            eff = int(np.count_nonzero(np.any(over > 0, axis=1)))
            ev = f"range [{lo_f:.0f}, {hi_f:.0f}] rpm; commands beyond it by up to {max(over.max(), 0.0):.4g} rpm"
        elif f.kind == "rotor-stuck":
            r = f.rotor - 1
            before = dly[k, r] if sch.lo is None or sch.hi is None else np.clip(dly[k, r], sch.lo[k, r], sch.hi[k, r])
            diff = np.abs(before - f.severity)
            eff = int(np.count_nonzero(diff > 0))
            ev = f"rotor {f.rotor} held at {f.severity:g} rpm, up to {diff.max():.4g} rpm from its command"
        elif f.kind == "torque-pulse":
            eff = win
            ev = f"{f.severity:g} N m about {f.axis} for {win} ticks"
        elif f.kind == "rotor-thrust-loss":
            g0, g1 = info["gain"]
            eff = win if g1 != g0 else 0
            w = rpm_to_rad_s(sent[k, f.rotor - 1])
            ev = (f"rotor {f.rotor} thrust gain {g0:g} -> {g1:g} N for {win} ticks; commanded thrust reduced by up to "
                  f"{(g0 - g1) * float(np.max(rotors.ctrl(w))):.4g} N")
        elif f.kind == "friction-change":
            fl0, fl1 = info["friction"]
            eff = win if np.any(fl0 != fl1) else 0
            ev = (f"Coulomb friction {np.array2string(fl0, precision=4)} -> {np.array2string(fl1, precision=4)} N m"
                  + ("" if eff else " (nothing to scale)"))
        elif f.kind == "added-mass":
            m0, m1, pos = info["mass"]
            eff = win
            ev = f"body mass {m0:.4g} -> {m1:.4g} kg, point mass at {np.array2string(pos, precision=3)} m (body frame)"
        out.append(FaultEffect(f.name, f.kind, f.start_s, f.end_s, win, eff, eff > 0, ev))
    return tuple(out)


class NoGoodSample(Exception):
    """The AHRS guard rejected a sample and has no earlier good one to hold (the loop ends the run)."""


class AhrsFaults:
    """The AHRS-stage hook: the sample's faults, then the sample guard.

    Called once per tick with the AHRS output after the noise (yaw wrapped), before the
    controller sees it.  Keeps the output before the faults (`raw`) and the samples the
    guard rejected (`rejected`), one row per tick.

    Args:
        sch: the compiled schedule (its AHRS arrays).
    """

    __slots__ = ("raw", "rejected", "_noise_add", "_rate_scale", "_hold", "_g_chan", "_g_val", "_prev", "_last_good")

    def __init__(self, sch: FaultSchedule) -> None:
        self.raw = np.empty((sch.n, 6))  # AHRS output before the faults [rad, rad/s]
        self.rejected = np.zeros(sch.n, dtype=bool)
        self._noise_add, self._rate_scale, self._hold = sch.noise_add, sch.rate_scale, sch.hold
        self._g_chan, self._g_val = sch.garbage_chan, sch.garbage_val
        self._prev: np.ndarray | None = None  # the previous output (what a held sample repeats)
        self._last_good: np.ndarray | None = None  # the last sample the guard passed

    def __call__(self, k: int, y: np.ndarray, noise_k: np.ndarray) -> np.ndarray:
        """The sample the controller gets at tick k.

        Args:
            k: tick index.
            y: AHRS output (6,) [rad, rad/s], yaw wrapped; may be changed in place.
            noise_k: the AHRS noise of this tick (6,), so that gyro-scale scales the rate alone.

        Raises:
            NoGoodSample: the guard rejected the sample and no good one came before.
        """
        self.raw[k] = y
        if self._rate_scale is not None:
            y[3:] += self._rate_scale[k] * (y[3:] - noise_k[3:])
        if self._noise_add is not None:
            y += self._noise_add[k]
            y[2] = (y[2] + math.pi) % (2.0 * math.pi) - math.pi
        if self._hold is not None and self._hold[k] and self._prev is not None:
            y = self._prev.copy()
        self._prev = y
        if self._g_chan is not None and self._g_val is not None and self._g_chan[k] >= 0:
            y = y.copy()
            y[self._g_chan[k]] = self._g_val[k]
        # the sample guard: a non-finite or impossible sample never reaches the controller
        angle_max, rate_max = math.pi, RATE_RANGE_RAD_S
        if not (math.isfinite(y.sum()) and abs(y[0]) <= angle_max and abs(y[1]) <= angle_max
                and abs(y[2]) <= angle_max and abs(y[3]) <= rate_max and abs(y[4]) <= rate_max
                and abs(y[5]) <= rate_max):
            self.rejected[k] = True
            if self._last_good is None:
                raise NoGoodSample(f"AHRS sample {y.tolist()} is not finite or out of range and there is no good "
                                   "sample to hold")
            return self._last_good.copy()
        self._last_good = y
        return y


class CommandFaults:
    """The command-stage hook: delay (the plan's, latency, jitter), tighter ESC range, stuck rotor.

    Called once per tick with the rotor commands after disturbance and ESC clipping; returns
    what the motors get.  Keeps, per tick, the commands it was given (`requested`) and the
    ones after the delay (`delayed`).

    Args:
        sch: the compiled schedule (its command arrays).
        delay_ticks: the plan's computation delay, used when no latency or jitter fault exists.
        initial_rpm: rotor speeds (4,) [rpm] held before the first delayed command arrives.
    """

    __slots__ = ("_delay", "_lo", "_hi", "_stuck", "_initial", "_applied", "_req", "_dly")

    def __init__(self, sch: FaultSchedule, delay_ticks: int, initial_rpm: list[float]) -> None:
        delay = sch.delay if sch.delay is not None else np.full(sch.n, delay_ticks, dtype=np.int64)
        self._delay = delay.tolist()  # lists per tick: cheaper than numpy rows in the loop
        self._lo = None if sch.lo is None else sch.lo.tolist()
        self._hi = None if sch.hi is None else sch.hi.tolist()
        self._stuck = None if sch.stuck is None else [[(i, v) for i, v in enumerate(row) if v == v]
                                                       for row in sch.stuck.tolist()]
        self._initial = [float(v) for v in initial_rpm]
        self._applied = -1  # the newest tick whose command has reached the motors
        self._req: list[list[float]] = []
        self._dly: list[list[float]] = []

    def __call__(self, k: int, clipped: list[float]) -> tuple[list[float], float | None]:
        """Rotor commands (4,) [rpm] sent at tick k, and by how much the tighter ESC range cut
        them (the largest cut [rpm]; None when it did not cut)."""
        self._req.append(clipped)
        self._applied = applied = max(self._applied, k - self._delay[k])  # jitter never sends an older command
        held = self._req[applied] if applied >= 0 else self._initial
        self._dly.append(held)
        held = list(held)
        cut = None
        if self._lo is not None and self._hi is not None:
            lo_k, hi_k = self._lo[k], self._hi[k]
            tight = [lo_k[i] if held[i] < lo_k[i] else hi_k[i] if held[i] > hi_k[i] else held[i] for i in range(4)]
            if tight != held:
                cut = max(abs(a - b) for a, b in zip(held, tight))
            held = tight
        if self._stuck is not None:
            for i, v in self._stuck[k]:
                held[i] = v
        return held, cut

    def requested(self, k: int) -> np.ndarray:
        """Commands given to the hook over the first k ticks (k, 4) [rpm]."""
        return np.array(self._req[:k], dtype=float).reshape(-1, 4)

    def delayed(self, k: int) -> np.ndarray:
        """The same after the delay, before range and stuck rotor (k, 4) [rpm]."""
        return np.array(self._dly[:k], dtype=float).reshape(-1, 4)


class ModelEvents:
    """The model-event hook: at a window edge, the model edits of the faults active from then on.

    Args:
        events: tick -> edits, each a callable on the MjModel the run steps (a copy of the rig's).
    """

    __slots__ = ("_events",)

    def __init__(self, events: dict[int, list[Callable[[mujoco.MjModel], None]]]) -> None:
        self._events = events

    def __call__(self, k: int, model: mujoco.MjModel) -> None:
        """Apply the edits of tick k (at the top of the tick, before the state is read)."""
        edits = self._events.get(k)
        if edits is not None:
            for edit in edits:
                edit(model)


@dataclasses.dataclass(frozen=True)
class FaultHooks:
    """A plan's faults as the loop's hooks, one run's worth (the hooks keep that run's records).

    Attributes:
        faults: the plan's faults.
        schedule: their compiled per-tick arrays.
        ahrs: the AHRS-stage hook, or None (no AHRS fault: no guard either).
        command: the command-stage hook, or None.
        model: the model-event hook, or None.
        torque_add: (n, 3) body torque the torque-pulse faults add to the disturbance [N m], or None.
    """

    faults: tuple[Fault, ...]
    schedule: FaultSchedule
    ahrs: AhrsFaults | None
    command: CommandFaults | None
    model: ModelEvents | None
    torque_add: np.ndarray | None

    def __post_init__(self) -> None:
        if len(self.faults) != len(self.schedule.per_fault):
            raise ValueError(f"FaultHooks: {len(self.faults)} faults but {len(self.schedule.per_fault)} compiled")

    @classmethod
    def compile(cls, faults: tuple[Fault, ...], rig: Rig, model: mujoco.MjModel, t_s: np.ndarray, seed: int,
                delay_ticks: int, hover_rpm: float, initial_rpm: list[float]) -> FaultHooks:
        """The hooks of a plan's faults (arguments as `compile_faults`; initial_rpm as `CommandFaults`)."""
        sch = compile_faults(faults, rig, model, t_s, seed, delay_ticks, hover_rpm)
        return cls(tuple(faults), sch, AhrsFaults(sch) if sch.ahrs else None,
                   CommandFaults(sch, delay_ticks, initial_rpm) if sch.command else None,
                   None if sch.events is None else ModelEvents(sch.events), sch.torque_add)

    def effects(self, t_s: np.ndarray, state: np.ndarray, measured: np.ndarray, sent: np.ndarray, n_done: int,
                rotors) -> tuple[FaultEffect, ...]:
        """`effects` of the faults over the first n_done ticks, from the hooks' records.

        Args:
            t_s: tick times (n,) [s].
            state: true state (n_done, 6) [rad, rad/s].
            measured: what the controller got (n, 6).
            sent: rotor commands sent (n, 4) [rpm].
            n_done: ticks run.
            rotors: the rig's rotor constants (the thrust curve).
        """
        raw, rejected = (None, None) if self.ahrs is None else (self.ahrs.raw, self.ahrs.rejected)
        req, dly = (None, sent) if self.command is None else (self.command.requested(n_done),
                                                              self.command.delayed(n_done))
        return effects(self.faults, self.schedule, t_s, state, raw, measured, rejected, req, dly, sent, n_done,
                       rotors)
