"""Controllers by name, designed for a rig variant at a rate.

`gammas` selects the design model: "model" (the variant's own Gamma from its MuJoCo
inertia, with its pendulum term) or "paper" (Table 10, no pendulum term).
"""

from __future__ import annotations

from quad3dof.control.base import Controller, channel_models
from quad3dof.control.lqir import Lqir, LqirWeights
from quad3dof.twin.errors import InputError
from quad3dof.twin.gamma import TABLE10, Gamma
from quad3dof.twin.linear import hover_physics, rig_gamma
from quad3dof.twin.model import Rig, build

CONTROLLERS = {"lqir": "LQR with integral action on (rate, angle, integral), designed for the sampled loop (dlqr)"}
GAMMA_SOURCES = ("model", "paper")


def design_gamma(rig: Rig, gammas: str = "model") -> tuple[Gamma, tuple[float, float], tuple[float, float, float]]:
    """Gamma, pendulum moments and damping of the design model.

    Locked-axis variants are designed from the same rig with all axes free.
    """
    if gammas not in GAMMA_SOURCES:
        raise InputError("gammas", f"one of {', '.join(GAMMA_SOURCES)}", gammas)
    if gammas == "paper":
        return TABLE10, (0.0, 0.0), (0.0, 0.0, 0.0)
    full = rig if len(rig.free) == 3 else build(rig.variant if rig.variant in ("nominal", "ideal", "added-mass") else "nominal")
    hp = hover_physics(full)
    return rig_gamma(full), hp.mgh_nm, hp.damping


def make(name: str, rig: Rig, rate_hz: float, gammas: str = "model") -> Controller:
    """Design the named controller for a rig at a controller rate [Hz]."""
    if name not in CONTROLLERS:
        raise InputError("controller", f"one of {', '.join(CONTROLLERS)}", name)
    gamma, mgh, damping = design_gamma(rig, gammas)
    return Lqir.design(gamma, channel_models(gamma, mgh, damping), LqirWeights(), 1.0 / rate_hz)
