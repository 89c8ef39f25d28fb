"""Replaying a rig log's rotor commands on the twin, open loop, from the log's first row."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from quad3dof.control import registry
from quad3dof.twin import logio, loop, model
from quad3dof.twin.ahrs import AhrsConfig
from quad3dof.core.errors import InputError
from quad3dof.twin.model import AXES, MODEL_PATH, Rig
from quad3dof.twin.units import DEG_PER_RAD


@dataclasses.dataclass(frozen=True)
class ReplayResult:
    """A replay.

    Attributes:
        rig: the variant that ran.
        log: the log replayed.
        trajectory: the twin's run (up to a divergence or a stop).
        status: "completed", "diverged" or "interrupted".
        reason: why it did not complete (None when it did).
        rate_hz: the log's row rate, the replay's controller rate [Hz].
        rmse_deg: per free axis, the twin's angle against the log's [deg].
    """

    rig: Rig
    log: logio.Log
    trajectory: loop.Trajectory
    status: str
    reason: str | None
    rate_hz: float
    rmse_deg: dict[str, float]


def replay(log_path: Path | str, variant: str = "nominal", free: str | None = None, model_path=MODEL_PATH,
           record_poses: bool = True, should_stop: Callable[[], bool] | None = None) -> ReplayResult:
    """Replay a CSV rig log: the twin starts at the log's first attitude and rates with the
    rotors at the first command, and plays the commands at the log's row rate.

    Raises:
        InputError: a bad log (named by file, row, column), free axes (field "free"), a row
            spacing that is not even or does not divide the physics rate.
    """
    log = logio.read_csv(log_path)
    axes = model.parse_axes(free, "free") if free else None
    rig = model.build(variant, free=axes, path=model_path)
    dt = np.diff(log.t_s)
    if len(log.t_s) < 2 or np.max(np.abs(dt - dt.mean())) > 1e-6 * max(1.0, dt.mean()) + 1e-9:
        raise InputError(f"{log_path}: column t_s", "evenly spaced rows (one row per controller tick)",
                         f"spacing {dt.min():.6g} to {dt.max():.6g} s" if len(dt) else "one row")
    rate = round(1.0 / float(dt.mean()), 6)
    try:
        registry.check_rate(rig.timestep_s, rate)
    except InputError as exc:
        raise InputError(f"{log_path}: column t_s (row spacing {float(dt.mean()):.6g} s)", exc.expected,
                         exc.found) from None
    omega_rpm = log.omega_rpm
    assert omega_rpm is not None  # read_csv requires the omega1..4_rpm columns
    x0 = np.where([a in rig.free for a in AXES], log.attitude[0], 0.0)
    w0 = np.where([a in rig.free for a in AXES], log.rates[0], 0.0)
    plan = loop.RunPlan(duration_s=len(log.t_s) / rate, rate_hz=rate, attitude0_deg=tuple(np.degrees(x0)),
                        rates0_dps=tuple(np.degrees(w0)), omega0_rpm=tuple(omega_rpm[0]),
                        ahrs=AhrsConfig.noiseless(), record_poses=record_poses)
    try:  # the log's first row must be a state the twin can start from
        loop.initial_data(rig, plan, rig.rotors.omega_mean_rpm)
    except InputError as exc:
        raise InputError(f"{log_path}: row 2 ({exc.where})", exc.expected, exc.found) from None
    status, reason = "completed", None
    try:
        traj = loop.simulate(rig, plan, loop.Playback(omega_rpm), should_stop=should_stop)
    except loop.DivergedRun as exc:
        traj, status, reason = exc.trajectory, "diverged", str(exc)
    except loop.InterruptedRun as exc:
        traj, status, reason = exc.trajectory, "interrupted", str(exc)
    n = len(traj.t_s)
    err = {}
    for i, axis in enumerate(AXES):
        if axis in rig.free and n:
            e = traj.state[:n, i] - log.attitude[:n, i]
            if axis == "yaw":
                e = (e + np.pi) % (2 * np.pi) - np.pi
            err[axis] = float(np.sqrt(np.mean(e**2)) * DEG_PER_RAD)
    return ReplayResult(rig, log, traj, status, reason, rate, err)
