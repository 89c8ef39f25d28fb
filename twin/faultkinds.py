"""The fault kinds: what each kind targets and what its severity means (a light table: the
command line lists and checks kinds without importing the simulation; `twin.faults` compiles
and applies them)."""

from __future__ import annotations

import dataclasses

#: ahrs-noise-burst: rate noise [deg/s] per deg of angle noise (the default AHRS's 0.3 / 0.05).
BURST_RATE_PER_ANGLE = 6.0
#: added-mass: distance of the point mass from the pivot along the rotor's arm [m].
ADDED_MASS_ARM_M = 0.1


@dataclasses.dataclass(frozen=True)
class KindInfo:
    """What the severity of a kind means and what the fault targets.

    Attributes:
        severity: meaning and unit of the severity.
        target: "rotor" (rotor required), "rotor?" (optional, None = all four), "axis"
            (required), "axis?" (optional, None = all three), or "" (no target).
        integer: the severity must be a whole number.
    """

    severity: str
    target: str
    integer: bool = False


KINDS: dict[str, KindInfo] = {
    "rotor-thrust-loss": KindInfo("fraction of the rotor's thrust (and drag torque) lost, 0 < s <= 1; 1 = total loss",
                                  "rotor"),
    "rotor-stuck": KindInfo("speed the rotor is held at [rpm], inside the ESC range", "rotor"),
    "rotor-saturation": KindInfo("headroom left about hover [rpm], s > 0: the ESC range narrows to "
                                 "[hover - s, hover + s] (inside the normal range)", "rotor?"),
    "latency": KindInfo("extra delay of the rotor commands [ticks], integer >= 1", "", True),
    "jitter": KindInfo("largest extra delay [ticks], integer >= 1; each tick's delay is drawn from 0..s "
                       "(commands never go back in time)", "", True),
    "ahrs-noise-burst": KindInfo(f"extra white noise: s [deg] on angles, {BURST_RATE_PER_ANGLE:g} s [deg/s] on rates, "
                                 "s > 0", ""),
    "ahrs-frozen": KindInfo("1 (no magnitude: the AHRS repeats its output of the window's first tick)", ""),
    "ahrs-dropout": KindInfo("fraction of samples dropped in the window, 0 < s <= 1 (a dropped sample repeats "
                             "the previous output)", ""),
    "ahrs-corrupt": KindInfo("fraction of the sensor's packets in the window corrupted on the wire, 0 < s <= 1 (its "
                             "checksum drops a corrupted packet: the previous output repeats)", ""),
    "ahrs-slow": KindInfo("the AHRS updates every s ticks, integer >= 2 (the others repeat the previous output)",
                          "", True),
    "gyro-bias": KindInfo("rate bias step [deg/s], non-zero", "axis?"),
    "gyro-scale": KindInfo("rate scale error: the gyro reads (1 + s) times the rate, s > -1, non-zero", "axis?"),
    "ahrs-nan": KindInfo("fraction of samples in the window replaced by garbage (NaN, +-Inf, 1e6 in one channel), "
                         "0 < s <= 1", ""),
    "torque-pulse": KindInfo("body torque about the axis [N m], non-zero", "axis"),
    "friction-change": KindInfo("factor on the gimbal joints' Coulomb friction, s >= 0, s != 1", "axis?"),
    "added-mass": KindInfo(f"point mass [kg] on the rotor's arm, {ADDED_MASS_ARM_M:g} m from the pivot, s > 0",
                           "rotor"),
}
KIND_NAMES = tuple(KINDS)
