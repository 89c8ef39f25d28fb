"""The rig's named variants: what each is and which gimbal axes it leaves free.

A light table (no MuJoCo import), read by the command line's parser and `quad3dof list`;
`twin.model` holds each variant's MjSpec edit and checks that both tables name the same
variants.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from quad3dof.core.errors import InputError

#: the shipped MJCF of the rig (the single source of truth of its numbers)
MODEL_PATH = Path(__file__).resolve().parent.parent / "models" / "quad3dof.xml"
#: the rig's identified parameters (written by quad3dof identify), applied to the MJCF by the
#: `nominal` variant and the variants built on it
IDENTIFIED_PATH = MODEL_PATH.parent / "rig.toml"
AXES = ("roll", "pitch", "yaw")


@dataclasses.dataclass(frozen=True)
class VariantInfo:
    """A named variant: its description and the axes it leaves free (roll, pitch, yaw order)."""

    name: str
    description: str
    free: tuple[str, ...] = AXES


VARIANTS: tuple[VariantInfo, ...] = (
    VariantInfo("nominal", "the rig as identified from its logs (models/rig.toml on the MJCF: thrust curve per rotor, "
                "CG vector, friction; quad3dof identify)"),
    VariantInfo("handbook", "the MJCF's hand-set values (Table 1, stops, CG 2 cm above the pivot, bearing friction, "
                "motor lag)"),
    VariantInfo("ideal", "the paper's rigid body exactly: massless rings, no lag, friction or stops, CG at the pivot"),
    VariantInfo("added-mass", "nominal plus 50 g on the roll arm and 100 g on the pitch arm (paper 5.4.3)"),
    VariantInfo("roll", "nominal with pitch and yaw locked (Table 9 scenario I, roll free)", ("roll",)),
    VariantInfo("pitch", "nominal with roll and yaw locked (Table 9 scenario I, pitch free)", ("pitch",)),
    VariantInfo("yaw", "nominal with roll and pitch locked (Table 9 scenario I, yaw free)", ("yaw",)),
    VariantInfo("roll-pitch", "nominal with yaw locked (Table 9 scenario II)", ("roll", "pitch")),
)
#: the mixer's hover speed Om of the identified rig [rpm]: the rig's own 3-DoF LQIR-DG run
#: (rig-data manifest, 3DOF_LQIDG.mat, hover_rpm = 3500; its roll-pitch runs used 2000-2050 with
#: yaw locked).  At the MJCF's 2000 rpm (Table 1's Om) the identified rotors give so little
#: thrust (0.24 N each) that holding the frame level against its CG offset (5 mm forward, 0.09 N m
#: of pitch) puts rotor 3 on the ESC's 1300 rpm floor: the rig's operators raised the hover for
#: the same reason.
RIG_HOVER_RPM = 3500.0
#: the variants that free every axis (any subset can be freed on them)
FULL = ("nominal", "handbook", "ideal", "added-mass")
NAMES = tuple(v.name for v in VARIANTS)


def timestep_s(path: Path | str = MODEL_PATH) -> float:
    """The physics timestep an MJCF sets (`<option timestep>`, MuJoCo's default 0.002 s when
    absent) [s], read without MuJoCo (for checking a controller rate up front)."""
    try:
        root = ElementTree.parse(str(path)).getroot()
    except (OSError, ElementTree.ParseError) as exc:
        raise InputError(str(path), "a readable MJCF model", str(exc).splitlines()[0] if str(exc) else "unreadable") \
            from None
    option = root.find("option")
    if option is None:
        return 0.002
    try:
        return float(option.get("timestep", "0.002"))
    except ValueError:
        raise InputError(f"{path}: option timestep", "a number [s]", option.get("timestep")) from None


def steps_per_tick(timestep_s: float, rate_hz: float) -> int:
    """Physics steps per controller tick, refusing rates that do not divide the physics rate
    (InputError on the field "rate_hz")."""
    if isinstance(rate_hz, bool) or not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError("rate_hz", "a positive controller rate [Hz]", rate_hz)
    physics_hz = 1.0 / timestep_s
    n = physics_hz / rate_hz
    if abs(n - round(n)) > 1e-9 * n or round(n) < 1:
        raise InputError("rate_hz", f"a rate that divides the physics rate {physics_hz:g} Hz "
                         f"(e.g. 50, 100, 250, 500 Hz)", f"{rate_hz:g} Hz ({n:.4g} steps per tick)")
    return int(round(n))
