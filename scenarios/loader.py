"""Load and validate scenario TOML files.

Every key is checked: unknown keys, wrong types and out-of-range values are InputError
naming the file and the key.  Scenario files ship in this folder; `find` resolves a
name ("regulation") or a path.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from quad3dof import scenarios
from quad3dof.control.registry import NAMES as CONTROLLERS
from quad3dof.twin.ahrs import RATE_KINDS, AhrsConfig
from quad3dof.twin import faults as faultlib
from quad3dof.core import tomlfile
from quad3dof.core.errors import InputError, UnknownKey
from quad3dof.twin.loop import RunPlan
from quad3dof.twin.metrics import Metrics
from quad3dof.twin.model import VARIANT_NAMES
from quad3dof.twin.schedule import SETPOINT_TYPES, RotorSpeedStep, Setpoint, TorquePulse

SCENARIO_DIR = scenarios.SCENARIO_DIR
CONTROLLER_NAMES = CONTROLLERS


@dataclasses.dataclass(frozen=True)
class Expect:
    """Pass criteria, over the free axes; None: not checked.

    Attributes:
        final_error_deg: max over axes of the mean |error| over the last settle_window_s [deg].
        rmse_deg: max per-axis RMSE [deg].
        peak_error_deg: max |error| [deg].
        saturation_time_s: max time with a rotor command clipped [s].
        settle_window_s: window of final_error_deg [s].
    """

    final_error_deg: float | None = None
    rmse_deg: float | None = None
    peak_error_deg: float | None = None
    saturation_time_s: float | None = None
    settle_window_s: float = 5.0
    by_controller: tuple[tuple[str, Expect], ...] = ()

    def for_controller(self, name: str) -> Expect:
        """The criteria for one controller: its [expect.NAME] table over the defaults."""
        for key, sub in self.by_controller:
            if key == name:
                return sub
        return self

    def check(self, metrics: Metrics) -> list[str]:
        """Failed criteria as readable lines (empty: pass)."""
        fails = []
        for key in ("final_error_deg", "rmse_deg", "peak_error_deg"):
            limit = getattr(self, key)
            if limit is None:
                continue
            for axis, v in getattr(metrics, key).items():
                if not v <= limit:
                    fails.append(f"{key}[{axis}] = {v:.3f} > {limit}")
        if self.saturation_time_s is not None and not metrics.saturation_time_s <= self.saturation_time_s:
            fails.append(f"saturation_time_s = {metrics.saturation_time_s:.3f} > {self.saturation_time_s}")
        return fails


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A scenario file.

    Attributes:
        name: the scenario's name (output folder and file stem).
        description: one line.
        variant: rig variant that runs.
        design_variant: variant the controller is designed for (None: the same).
        controller: controller name.
        plan: the run plan (duration, rate, initial state, set-points, disturbances, AHRS, seed).
        expect: pass criteria.
        source: the file.
    """

    name: str
    description: str
    variant: str
    design_variant: str | None
    controller: str
    plan: RunPlan
    expect: Expect
    source: str


_TOP = {"name": str, "description": str, "variant": str, "design_variant": str, "controller": str, "duration_s": float,
        "rate_hz": float, "delay_ticks": int, "seed": int, "initial": dict, "setpoint": dict, "ahrs": dict,
        "disturbance": list, "fault": list, "expect": dict}
_INITIAL = {"attitude_deg": (float, 3), "rates_dps": (float, 3)}
_SETPOINT = {"type": str, "attitude_deg": (float, 3), "amplitude_deg": (float, 3), "frequency_hz": float,
             "start_s": float}
_AHRS = {"angle_noise_deg": float, "rate_noise_dps": float, "rate_bias_dps": (float, 3), "rates": str}
_DIST = {"type": str, "start_s": float, "end_s": float, "delta_rpm": (float, 4), "torque_nm": (float, 3)}
_EXPECT = {"final_error_deg": float, "rmse_deg": float, "peak_error_deg": float, "saturation_time_s": float,
           "settle_window_s": float}


def _value(where: str, v, kind):
    if isinstance(kind, tuple):
        typ, n = kind
        if not isinstance(v, list) or len(v) != n:
            raise InputError(where, f"a list of {n} numbers", v)
        return tuple(_value(f"{where}[{i}]", x, typ) for i, x in enumerate(v))
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(where, "a finite number", v)
        return float(v)
    if kind is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(where, "an integer", v)
        return v
    if not isinstance(v, kind):
        raise InputError(where, f"a {kind.__name__} (TOML {'table' if kind is dict else kind.__name__})", v)
    return v


def _table(src: str, prefix: str, table: dict, schema: dict) -> dict:
    out = {}
    for key, v in table.items():
        where = f"{src}: {prefix}{key}"
        if key not in schema:
            raise UnknownKey(where, key, schema)
        out[key] = _value(where, v, schema[key])
    return out


def _positive(src: str, key: str, v: float) -> None:
    if not v > 0:
        raise InputError(f"{src}: {key}", "a value > 0", v)


def parse(src: str, doc: dict) -> Scenario:
    """Validate a parsed TOML document into a Scenario."""
    top = _table(src, "", doc, _TOP)
    for key in ("name", "duration_s"):
        if key not in top:
            raise InputError(f"{src}: {key}", "present (required)", "missing")
    if not top["name"] or not all(c.isalnum() or c in "-_." for c in top["name"]) or top["name"][0] == ".":
        # the name is the stem of the output files: no path separators, no hidden files
        raise InputError(f"{src}: name", "a file-name stem of letters, digits, '-', '_' or '.' "
                         "(not starting with '.')", top["name"])
    for key, allowed in (("variant", VARIANT_NAMES), ("design_variant", VARIANT_NAMES),
                         ("controller", CONTROLLER_NAMES)):
        if key in top and top[key] not in allowed:
            raise InputError(f"{src}: {key}", f"one of {', '.join(allowed)}", top[key])
    _positive(src, "duration_s", top["duration_s"])
    if "rate_hz" in top:
        _positive(src, "rate_hz", top["rate_hz"])
    if top.get("delay_ticks", 0) not in (0, 1):
        raise InputError(f"{src}: delay_ticks", "0 or 1", top["delay_ticks"])
    if top.get("seed", 0) < 0:
        raise InputError(f"{src}: seed", "an integer >= 0", top["seed"])
    initial = _table(src, "initial.", top.get("initial", {}), _INITIAL)
    sp = _table(src, "setpoint.", top.get("setpoint", {}), _SETPOINT)
    if sp.get("type", "constant") not in SETPOINT_TYPES:
        raise InputError(f"{src}: setpoint.type", f"one of {', '.join(SETPOINT_TYPES)}", sp["type"])
    if sp.get("type") == "square" and not sp.get("frequency_hz", 0.0) > 0:
        raise InputError(f"{src}: setpoint.frequency_hz", "a frequency > 0 [Hz] for a square wave",
                         sp.get("frequency_hz", "missing"))
    if not 0 <= sp.get("start_s", 0.0) < top["duration_s"]:
        raise InputError(f"{src}: setpoint.start_s", f"a time in [0, duration_s = {top['duration_s']:g}) [s]",
                         sp["start_s"])
    ah = _table(src, "ahrs.", top.get("ahrs", {}), _AHRS)
    if ah.get("rates", "body") not in RATE_KINDS:
        raise InputError(f"{src}: ahrs.rates", f"one of {', '.join(RATE_KINDS)}", ah["rates"])
    for key in ("angle_noise_deg", "rate_noise_dps"):
        if ah.get(key, 0.0) < 0:
            raise InputError(f"{src}: ahrs.{key}", "a value >= 0", ah[key])
    rotor_steps, pulses = [], []
    for i, d in enumerate(top.get("disturbance", [])):
        pre = f"disturbance[{i}]."
        if not isinstance(d, dict):
            raise InputError(f"{src}: disturbance[{i}]", "a table ([[disturbance]])", d)
        d = _table(src, pre, d, _DIST)
        for key in ("type", "start_s", "end_s"):
            if key not in d:
                raise InputError(f"{src}: {pre}{key}", "present (required)", "missing")
        if not 0 <= d["start_s"] < top["duration_s"]:
            raise InputError(f"{src}: {pre}start_s", f"a time in [0, duration_s = {top['duration_s']:g}) [s] "
                             "(the disturbance must act during the run)", d["start_s"])
        if not 0 <= d["start_s"] < d["end_s"]:
            raise InputError(f"{src}: {pre}end_s", f"a time after start_s = {d['start_s']}", d["end_s"])
        if d["type"] == "rotor-speed":
            if "delta_rpm" not in d or "torque_nm" in d:
                raise InputError(f"{src}: {pre}delta_rpm", "4 rotor speed changes [rpm] (and no torque_nm)", "missing")
            rotor_steps.append(RotorSpeedStep(d["start_s"], d["end_s"], d["delta_rpm"]))
        elif d["type"] == "torque":
            if "torque_nm" not in d or "delta_rpm" in d:
                raise InputError(f"{src}: {pre}torque_nm", "3 body torques [N m] (and no delta_rpm)", "missing")
            pulses.append(TorquePulse(d["start_s"], d["end_s"], d["torque_nm"]))
        else:
            raise InputError(f"{src}: {pre}type", "one of rotor-speed, torque", d["type"])
    raw_expect = dict(top.get("expect", {}))
    subs = {k: raw_expect.pop(k) for k in list(raw_expect) if isinstance(raw_expect[k], dict)}
    expect = _table(src, "expect.", raw_expect, _EXPECT)
    by_controller = []
    for key, table in subs.items():
        if key not in CONTROLLER_NAMES:
            raise UnknownKey(f"{src}: expect.{key}", key, [*_EXPECT, *CONTROLLER_NAMES],
                             "a criterion or a controller table")
        merged = {**expect, **_table(src, f"expect.{key}.", table, _EXPECT)}
        by_controller.append((key, Expect(**merged)))
    for prefix, table in [("expect.", expect)] + [(f"expect.{k}.", dict(e.__dict__)) for k, e in by_controller]:
        for key in _EXPECT:
            v = table.get(key)
            if v is None:
                continue
            if key == "settle_window_s" and not 0 < v <= top["duration_s"]:
                raise InputError(f"{src}: {prefix}{key}", f"a window in (0, duration_s = {top['duration_s']:g}] [s]", v)
            if not v >= 0:
                raise InputError(f"{src}: {prefix}{key}", "a limit >= 0 (a criterion that can hold)", v)
    expect["by_controller"] = tuple(by_controller)
    try:
        setpoint = Setpoint(**sp)
        ahrs = AhrsConfig(**ah)
    except ValueError as exc:
        raise InputError(src, str(exc)) from None
    plan = RunPlan(duration_s=top["duration_s"], rate_hz=top.get("rate_hz", 50.0),
                   delay_ticks=top.get("delay_ticks", 0), attitude0_deg=initial.get("attitude_deg", (0.0, 0.0, 0.0)),
                   rates0_dps=initial.get("rates_dps", (0.0, 0.0, 0.0)), setpoint=setpoint,
                   rotor_steps=tuple(rotor_steps), torque_pulses=tuple(pulses), ahrs=ahrs, seed=top.get("seed", 0),
                   faults=faultlib.parse(src, top.get("fault", [])))
    return Scenario(name=top["name"], description=top.get("description", ""), variant=top.get("variant", "nominal"),
                    design_variant=top.get("design_variant"), controller=top.get("controller", "lqir-dg"), plan=plan,
                    expect=Expect(**expect), source=src)


def load(path: Path | str) -> Scenario:
    """Read and validate one scenario file."""
    path = Path(path)
    return parse(str(path), tomlfile.read(path, "scenario TOML file"))


def names(kind: str = "scenario") -> list[str]:
    """Names of the shipped files of a kind ("scenario" or "comparison") in this folder."""
    return scenarios.names(kind)


def find(name_or_path: str) -> Scenario:
    """Load a shipped scenario by name, or a scenario file by path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return load(p)
    if name_or_path in names():
        return load(SCENARIO_DIR / f"{name_or_path}.toml")
    raise InputError("scenario", f"a scenario file or one of {', '.join(scenarios.names())}", name_or_path)
