"""The named terms of the Gamma identification model beyond the Gamma set, and the unit of
every fitted parameter (a light table: the command line checks `--extras` and `--fit`
names against it before any heavy import)."""

from __future__ import annotations

GAMMA_NAMES = tuple(f"G{i}" for i in range(1, 12))
EXTRA_GROUPS = {
    "cg": ("k_roll", "k_pitch"),
    "viscous": ("c_roll", "c_pitch", "c_yaw"),
    "coulomb": ("f_roll", "f_pitch", "f_yaw"),
    "motor": ("tau_motor",),
}
UNITS = {**{n: "1/(kg m^2)" for n in ("G3", "G4", "G8", "G11")},
         **{n: "-" for n in ("G1", "G2", "G5", "G6", "G7", "G9", "G10")},
         "k_roll": "rad/s^2", "k_pitch": "rad/s^2", "c_roll": "1/s", "c_pitch": "1/s", "c_yaw": "1/s",
         "f_roll": "rad/s^2", "f_pitch": "rad/s^2", "f_yaw": "rad/s^2", "tau_motor": "s"}
