"""The one controller registry: every controller the twin runs, by name.

Each entry says what the controller is, which presets it has, the function that designs it
(`control.designs`, resolved on first use so that reading the registry costs no import of
python-control or scipy: the command line's parser and `quad3dof list` read it), the search
space the tuner explores (log10 of its weights or gains, with bounds from the authors'
scripts, shared/tcacs.md) and whether the tuner's compiled fast model covers it.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable

from quad3dof.core.errors import InputError
from quad3dof.twin.variants import steps_per_tick

PRESETS = ("twin", "paper")
#: the slowest controller rate designed for [Hz] (the rig runs at 50 Hz): below about 0.1 Hz
#: the pendulum mode grows by e^(k T) per tick and the sampled designs overflow
MIN_RATE_HZ = 1.0
INPUT_UNITS = ("acceleration", "torque")
GAMMA_SOURCES = ("model", "paper")


@dataclasses.dataclass(frozen=True)
class SearchVariable:
    """One tuner variable: log10 of a weight or gain, within [low, high]."""

    name: str
    low: float
    high: float

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ValueError(f"SearchVariable {self.name}: low {self.low} must be below high {self.high}")


def _lq_space(states: tuple[str, ...], game: bool) -> tuple[SearchVariable, ...]:
    """Q per channel on the design state (roll, pitch in [1e-4, 1e4], yaw in [1e-6, 1e3]) and
    R_d in (1, 1e3] for the game (R = 1, so R_d > R)."""
    out = [SearchVariable(f"log10_q_{axis}_{st}", lo, hi)
           for axis, (lo, hi) in (("roll", (-4.0, 4.0)), ("pitch", (-4.0, 4.0)), ("yaw", (-6.0, 3.0)))
           for st in states]
    if game:
        out.append(SearchVariable("log10_r_d", 1e-3, 3.0))
    return tuple(out)


_PID_SPACE = tuple(SearchVariable(f"log10_{g}_{axis}", lo, hi) for axis in ("roll", "pitch", "yaw")
                   for g, (lo, hi) in (("kp", (-1.0, 2.5)), ("ki", (-2.0, 2.0)), ("kd", (-1.0, 2.0))))
_ADRC_SPACE = tuple(SearchVariable(f"log10_{g}_{axis}", lo, hi) for axis in ("roll", "pitch", "yaw")
                    for g, (lo, hi) in (("omega_c", (-0.5, 1.5)), ("omega_o", (0.0, 2.0))))


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """A registered controller.

    Attributes:
        name: the name on the command line and in scenario files.
        description: one line.
        design: "module:function" of its design function in `control.designs`,
            `f(entry, design_model, period_s, preset, options) -> Design`.
        tuning: the tuner's search variables (empty: nothing to tune).
        fast: the tuner's compiled fast model covers it (state feedback, ITSE).
        presets: the preset names it has.
    """

    name: str
    description: str
    design: str
    tuning: tuple[SearchVariable, ...] = ()
    fast: bool = False
    presets: tuple[str, ...] = PRESETS

    @property
    def tunable(self) -> bool:
        """The tuner can search its weights."""
        return bool(self.tuning)

    def design_function(self) -> Callable:
        """The design function (imported on first use)."""
        module, _, attr = self.design.partition(":")
        return getattr(importlib.import_module(module), attr)


_DESIGN = "quad3dof.control.designs"
CONTROLLERS: tuple[ControllerEntry, ...] = (
    ControllerEntry("lqr", "LQR on (rate, angle), no integral action (python-control lqr / dlqr)",
                    f"{_DESIGN}:state_feedback", _lq_space(("rate", "angle"), False), fast=True),
    ControllerEntry("lqir", "LQR with integral action on (rate, angle, integral) (lqr / dlqr)",
                    f"{_DESIGN}:state_feedback", _lq_space(("rate", "angle", "int"), False), fast=True),
    ControllerEntry("lqir-dg", "zero-sum game LQIR-DG: control against the worst-case input disturbance "
                    "(paper eq. 21-25)", f"{_DESIGN}:state_feedback", _lq_space(("rate", "angle", "int"), True),
                    fast=True),
    ControllerEntry("lqir-dg-mimo", "LQIR-DG as one coupled MIMO game on 9 states, torque inputs (B couples roll "
                    "and yaw via G4)", f"{_DESIGN}:mimo"),
    ControllerEntry("lqir-dg-authors", "the authors' computation: open-loop Nash Riccati ODEs over 15 s, 4-state "
                    "(rig files' gains)", f"{_DESIGN}:authors_nash"),
    ControllerEntry("pid", "PID per axis with derivative filter and anti-windup (paper Table 12)",
                    f"{_DESIGN}:observer_loop", _PID_SPACE),
    ControllerEntry("adrc", "linear ADRC: extended-state observer, bandwidth parametrization",
                    f"{_DESIGN}:observer_loop", _ADRC_SPACE),
    ControllerEntry("dobc", "PID inner loop with a disturbance observer (Q-filter)", f"{_DESIGN}:observer_loop",
                    _PID_SPACE + (SearchVariable("log10_omega_q", 0.0, 2.0),)),
)
NAMES = tuple(c.name for c in CONTROLLERS)
TUNABLE = tuple(c.name for c in CONTROLLERS if c.tunable)
FAST = tuple(c.name for c in CONTROLLERS if c.fast)


def get(name: str, field: str = "controller") -> ControllerEntry:
    """The entry of a controller, or InputError naming `field` and the registered names."""
    for c in CONTROLLERS:
        if c.name == name:
            return c
    raise InputError(field, f"one of {', '.join(NAMES)}", name)


def tunable(name: str, field: str = "controller") -> ControllerEntry:
    """The entry of a controller with weights to tune, or InputError naming `field`."""
    entry = get(name, field)
    if not entry.tunable:
        raise InputError(field, f"one of {', '.join(TUNABLE)} (the others have no weights to tune)", name)
    return entry


def check_rate(timestep_s: float, rate_hz: float) -> int:
    """Physics steps per tick of a controller rate: a rate >= MIN_RATE_HZ that divides the
    physics rate 1 / timestep_s (InputError on the field "rate_hz" otherwise).  The one rate
    check: the designs, the runner and the command line's up-front check all call it."""
    steps = steps_per_tick(timestep_s, rate_hz)
    check_design_rate(rate_hz)
    return steps


def check_design_rate(rate_hz: float) -> None:
    """A rate a design can be made for: a finite number >= MIN_RATE_HZ (InputError "rate_hz")."""
    if isinstance(rate_hz, bool) or not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError("rate_hz", "a positive controller rate [Hz]", rate_hz)
    if rate_hz < MIN_RATE_HZ:
        raise InputError("rate_hz", f"a controller rate >= {MIN_RATE_HZ:g} Hz (the sampled designs overflow below)",
                         rate_hz)
