"""The fixed-rate control loop, written once and used by every run.

Physics steps at the model's timestep; the commander runs every ``steps_per_tick`` steps
with a zero-order hold, optionally one tick late (computation delay).  Each tick:

1. read the true attitude (twin.state.attitude) and form the AHRS measurement;
2. ask the commander for rotor speed commands [rpm];
3. add scheduled rotor-speed disturbances, clip to the ESC range, hold for the tick;
4. apply scheduled body-torque disturbances; step the physics;
5. refuse to go on when anything is non-finite, MuJoCo warned (any mjtWarning: MuJoCo
   resets a bad state and goes on; the run stops instead), or an angle left its range.

The loop is extended through hooks, one per fault stage, called only when a fault acts
there (twin/faults.py builds them, `FaultHooks.compile`, from per-tick arrays compiled
before the loop):

- model events (`ModelEvents`), at the top of a tick: thrust gain, friction, mass edited at
  the window edges on a copy of the model;
- the AHRS sample (`AhrsFaults`), after the noise and before the controller: the sample's
  faults, then the guard that rejects non-finite or out-of-range samples and holds the last
  good one;
- the rotor command (`CommandFaults`), between the commander and the motors: delay
  (latency, jitter, and then the plan's delay too), tighter ESC range, stuck rotor.

Torque-pulse faults add to the body-torque disturbance.  Without faults no hook exists and
the loop runs the same code as before them.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from quad3dof.twin.ahrs import AhrsConfig
from quad3dof.twin import rotors
from quad3dof.twin import faults as faultlib
from quad3dof.core.errors import DivergenceError, InputError
from quad3dof.twin.faults import Fault, FaultEffect
from quad3dof.twin.model import AXES, Rig
from quad3dof.twin.schedule import (RotorSpeedStep, Setpoint, TorquePulse, rotor_disturbance_rpm,
                                    torque_disturbance_nm)
from quad3dof.twin.state import attitude, set_attitude
from quad3dof.twin.kinematics import euler_rates
from quad3dof.twin.units import RPM_PER_RAD_S
from quad3dof.twin.variants import steps_per_tick  # noqa: F401 (the loop's rate rule, re-exported)

#: |pitch| beyond which a run is declared diverged: the ZYX gimbal locks at 90 deg [deg].
PITCH_LIMIT_DEG = 85.0
RECORDED_BODIES = ("yaw_ring", "pitch_ring", "quad", "rotor1", "rotor2", "rotor3", "rotor4")


class Commander(Protocol):
    """What the loop closes around: measurement and set-point in, rotor commands out.

    Two optional hooks, for a commander that reads the sensor's wire and drives the ESCs itself
    (the sketch on an emulated board, `embedded.fil`): a method `sensor_wire(events)`, called once
    before the first tick with the (n,) uint8 per-tick packet events of the plan's AHRS faults
    (`twin.faults.FaultSchedule.wire`: packet, silent, corrupt); and two attributes,
    `rotor_range_rpm` (lo, hi), the range the loop clips its commands to instead of the rig's
    ESC range (0 is a stopped motor), and `clip_rpm`, read after each command: how far the
    commander's own ESC clip cut it [rpm] (0: not at all), recorded as the loop's clip is.
    """

    def reset(self) -> None:
        """Forget all internal state (integrators, filters, delays)."""

    def command(self, k: int, y: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One tick.

        Args:
            k: tick index.
            y: AHRS measurement (phi, theta, psi, p, q, r) [rad, rad/s], (6,).
            ref: set-point (phi, theta, psi) [rad], (3,).

        Returns:
            Rotor speed commands (4,) [rpm], before clipping, and the body torque
            command (3,) [N m] behind them (zeros for open-loop playback).
        """


@dataclasses.dataclass(frozen=True)
class RunPlan:
    """Everything a run needs besides the rig and the commander.

    Attributes:
        duration_s: simulated time [s].
        rate_hz: controller rate [Hz]; must divide the physics rate.
        delay_ticks: computation delay, 0 or 1 tick.
        attitude0_deg: initial (roll, pitch, yaw) [deg].
        rates0_dps: initial body rates (p, q, r) [deg/s].
        omega0_rpm: initial rotor speeds (4,) [rpm]; None: the mixer's hover speed.
        setpoint: attitude set-point.
        rotor_steps: rotor-speed disturbances.
        torque_pulses: body-torque disturbances.
        ahrs: AHRS noise model.
        seed: seed of the AHRS noise.
        record_poses: keep every body's world pose per tick (for recordings).
        faults: injected faults (twin/faults.py); each must change the run (IneffectiveFault).
    """

    duration_s: float
    rate_hz: float = 50.0
    delay_ticks: int = 0
    attitude0_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rates0_dps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega0_rpm: tuple[float, float, float, float] | None = None
    setpoint: Setpoint = Setpoint()
    rotor_steps: tuple[RotorSpeedStep, ...] = ()
    torque_pulses: tuple[TorquePulse, ...] = ()
    ahrs: AhrsConfig = AhrsConfig()
    seed: int = 0
    record_poses: bool = True
    faults: tuple[Fault, ...] = ()

    def __post_init__(self) -> None:
        if not (isinstance(self.duration_s, (int, float)) and math.isfinite(self.duration_s) and self.duration_s > 0):
            raise InputError("duration_s", "a positive duration [s]", self.duration_s)
        if self.delay_ticks not in (0, 1):
            raise InputError("delay_ticks", "0 or 1", self.delay_ticks)
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise InputError("seed", "a non-negative integer", self.seed)
        if not isinstance(self.faults, tuple) or not all(isinstance(f, Fault) for f in self.faults):
            raise InputError("faults", "a tuple of twin.faults.Fault", self.faults)
        names = [f.name for f in self.faults]
        if len(set(names)) != len(names):
            raise InputError("faults", "distinct fault names", names)

    def n_ticks(self) -> int:
        """Number of controller ticks (rows of the trajectory)."""
        return int(round(self.duration_s * self.rate_hz))


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A run, one row per controller tick, SI units.

    Attributes:
        t_s: tick times (n,) [s].
        state: true (phi, theta, psi, p, q, r) (n, 6) [rad, rad/s].
        measured: AHRS output, same layout; yaw wrapped to [-pi, pi) (n, 6).
        ref: set-points (phi, theta, psi) (n, 3) [rad].
        omega_cmd_rpm: rotor speeds sent to the ESCs, after disturbance and clipping (n, 4) [rpm].
        omega_rpm: actual rotor speeds at the tick (n, 4) [rpm].
        torque_cmd_nm: commander's body torques (n, 3) [N m].
        torque_dist_nm: applied body-torque disturbance (n, 3) [N m].
        rotor_dist_rpm: applied rotor-speed disturbance (n, 4) [rpm].
        saturated: any rotor command clipped (n,).
        poses: world pose of RECORDED_BODIES per tick, (n, 7, 7) as pos xyz + quat wxyz; or None.
        rate_hz: controller rate [Hz].
        ahrs_raw: AHRS output before AHRS faults (n, 6); None without them.
        ahrs_rejected: samples the guard rejected, the last good one given instead (n,); None
            without AHRS faults.
        omega_req_rpm: rotor commands after disturbance and clipping, before command faults
            (latency, jitter, saturation, stuck rotor) (n, 4) [rpm]; None without them.
        faults: per fault, whether it took effect and the evidence.
        clip_rpm: per tick, the largest amount a rotor command was clipped by (n,) [rpm];
            None for trajectories not made by `simulate`.
    """

    t_s: np.ndarray
    state: np.ndarray
    measured: np.ndarray
    ref: np.ndarray
    omega_cmd_rpm: np.ndarray
    omega_rpm: np.ndarray
    torque_cmd_nm: np.ndarray
    torque_dist_nm: np.ndarray
    rotor_dist_rpm: np.ndarray
    saturated: np.ndarray
    poses: np.ndarray | None
    rate_hz: float
    ahrs_raw: np.ndarray | None = None
    ahrs_rejected: np.ndarray | None = None
    omega_req_rpm: np.ndarray | None = None
    faults: tuple[FaultEffect, ...] = ()
    clip_rpm: np.ndarray | None = None


class DivergedRun(DivergenceError):
    """A divergence with the trajectory up to (excluding) the offending tick.

    Attributes:
        quantity: the first offending quantity (e.g. "state q", "torque command L",
            "rotor command 2", "MuJoCo warning BADQACC", "pitch").
    """

    def __init__(self, t_s: float, reason: str, trajectory: Trajectory, quantity: str = "") -> None:
        super().__init__(t_s, reason)
        self.trajectory = trajectory
        self.quantity = quantity


class InterruptedRun(Exception):
    """A run stopped from outside (``should_stop`` answered True, e.g. after SIGINT or SIGTERM),
    with the trajectory up to (excluding) the tick it stopped at."""

    def __init__(self, t_s: float, reason: str, trajectory: Trajectory) -> None:
        super().__init__(f"interrupted at t = {t_s:.3f} s: {reason}")
        self.t_s = float(t_s)
        self.reason = reason
        self.trajectory = trajectory


@dataclasses.dataclass(frozen=True)
class LiveRows:
    """The rows of a run while `simulate` writes them, for its observer (row k is written at
    tick k; an observer told ``rows`` may read rows below it).  The arrays are the loop's own:
    read them, never write them.  `trajectory` copies a range out in the Trajectory's units.

    Attributes:
        rig: the variant that runs.
        plan: the run's plan.
        t_s, state, measured, ref, omega_cmd_rpm, torque_cmd_nm, torque_dist_nm,
        rotor_dist_rpm, saturated, clip_rpm: as the Trajectory's fields, all n rows.
        omega_rad_s: actual rotor speeds (n, 4) [rad/s] (the Trajectory's are in rpm).
        pose_pos, pose_quat: RECORDED_BODIES' world positions (n, 7, 3) [m] and quaternions
            wxyz (n, 7, 4); None without plan.record_poses.
    """

    rig: Rig
    plan: RunPlan
    t_s: np.ndarray
    state: np.ndarray
    measured: np.ndarray
    ref: np.ndarray
    omega_cmd_rpm: np.ndarray
    omega_rad_s: np.ndarray
    torque_cmd_nm: np.ndarray
    torque_dist_nm: np.ndarray
    rotor_dist_rpm: np.ndarray
    saturated: np.ndarray
    clip_rpm: np.ndarray
    pose_pos: np.ndarray | None
    pose_quat: np.ndarray | None

    def trajectory(self, start: int, stop: int) -> Trajectory:
        """Rows start..stop-1 as a Trajectory of copies (no fault effects: those come after the run)."""
        sl = slice(start, stop)
        poses = (None if self.pose_pos is None or self.pose_quat is None  # (both or neither)
                 else np.concatenate([self.pose_pos[sl], self.pose_quat[sl]], axis=2))
        return Trajectory(self.t_s[sl].copy(), self.state[sl].copy(), self.measured[sl].copy(), self.ref[sl].copy(),
                          self.omega_cmd_rpm[sl].copy(), self.omega_rad_s[sl] * RPM_PER_RAD_S,
                          self.torque_cmd_nm[sl].copy(), self.torque_dist_nm[sl].copy(),
                          self.rotor_dist_rpm[sl].copy(), self.saturated[sl].copy(), poses, self.plan.rate_hz,
                          clip_rpm=self.clip_rpm[sl].copy())


def initial_data(rig: Rig, plan: RunPlan, hover_rpm: float) -> mujoco.MjData:
    """MjData at the plan's initial attitude, rotors spinning at omega0 (no spin-up transient)."""
    data = mujoco.MjData(rig.model)
    try:
        set_attitude(rig, data, np.radians(plan.attitude0_deg), np.radians(plan.rates0_dps))
    except ValueError as exc:
        raise InputError("initial attitude", str(exc), plan.attitude0_deg) from None
    for i, axis in enumerate(AXES):
        lim = rig.limits_rad[i]
        if lim is not None and rig.qpos_adr[i] >= 0 and not lim[0] <= math.radians(plan.attitude0_deg[i]) <= lim[1]:
            raise InputError(f"initial attitude ({axis})", f"an angle inside the stops "
                             f"[{math.degrees(lim[0]):.1f}, {math.degrees(lim[1]):.1f}] deg", plan.attitude0_deg[i])
    omega0 = np.full(4, hover_rpm) if plan.omega0_rpm is None else np.asarray(plan.omega0_rpm, dtype=float)
    _apply_rotors(rig, data, omega0 / RPM_PER_RAD_S)
    for i, adr in enumerate(rig.rotor_dof_adr):
        data.qvel[adr] = omega0[i] / RPM_PER_RAD_S
    mujoco.mj_forward(rig.model, data)
    return data


def _apply_rotors(rig: Rig, data: mujoco.MjData, omega_rad_s: np.ndarray) -> None:
    """Set thrust ((Omega / W0)^n, the thrust curve), drag ((Omega / W0)^n_d) and spin (Omega)
    controls for rotors at steady speed Omega; the loop inlines the same per physics step
    (`twin.rotors`)."""
    ctrl = data.ctrl
    for i in range(4):
        w = omega_rad_s[i]
        ctrl[rig.thrust_act[i]] = rig.rotors.ctrl(w)
        ctrl[rig.drag_act[i]] = rig.rotors.drag_ctrl(w)
        ctrl[rig.spin_act[i]] = w


def simulate(rig: Rig, plan: RunPlan, commander: Commander, hover_rpm: float | None = None,
             should_stop: Callable[[], bool] | None = None,
             observer: Callable[[int, LiveRows], None] | None = None) -> Trajectory:
    """Run the fixed-rate loop.

    Args:
        rig: the compiled variant.
        plan: duration, rate, initial state, set-points, disturbances, AHRS, seed.
        commander: the controller (or playback) closing the loop.
        hover_rpm: initial rotor speed when plan.omega0_rpm is None [rpm].
        should_stop: asked at the top of every tick; True stops the run with InterruptedRun.
        observer: called at the end of every tick, once its row is written, with the rows
            written so far (k + 1) and the LiveRows; it should return fast (e.g. hand rows
            on every ~0.25 s of wall time); None (the default) costs one test per tick.

    Returns:
        The trajectory, one row per tick.

    Raises:
        InputError: a rate that does not divide the physics rate, bad initial state.
        DivergedRun: non-finite state or command, a MuJoCo warning, pitch beyond
            PITCH_LIMIT_DEG; carries the trajectory up to the failure.
        InterruptedRun: should_stop answered True; carries the trajectory up to that tick.
        IneffectiveFault: a fault that changed nothing during its window (an InputError).
    """
    model = copy.copy(rig.model) if faultlib.needs_model_copy(plan.faults) else rig.model
    nstep = steps_per_tick(rig.timestep_s, plan.rate_hz)
    n = plan.n_ticks()
    dt_tick = 1.0 / plan.rate_hz
    hover = rig.rotors.omega_mean_rpm if hover_rpm is None else hover_rpm
    data = initial_data(rig, plan, hover)
    commander.reset()
    rec = _Records(rig, plan, model, data, n)
    t, ref, noise, rotor_dist, torque_dist = rec.t_s, rec.ref, rec.noise, rec.rotor_dist, rec.torque_dist
    held = [float(hover)] * 4 if plan.omega0_rpm is None else [float(v) for v in plan.omega0_rpm]
    hooks = None if not plan.faults else faultlib.FaultHooks.compile(
        plan.faults, rig, model, t, plan.seed, plan.delay_ticks, hover, held)
    ahrs_hook, command_hook, model_hook = (None, None, None) if hooks is None else (hooks.ahrs, hooks.command,
                                                                                    hooks.model)
    has_torque_dist, has_rotor_dist = bool(np.any(torque_dist)), bool(np.any(rotor_dist))
    if hooks is not None and hooks.torque_add is not None:  # torque-pulse faults act as a disturbance
        torque_dist = rec.torque_dist = torque_dist + hooks.torque_add
        has_torque_dist = True
    euler_output, delayed = plan.ahrs.rates == "euler", bool(plan.delay_ticks)
    state, measured, omega_cmd = rec.state, rec.measured, rec.omega_cmd
    omega_act, torque_cmd = rec.omega_act, rec.torque_cmd
    saturated, clip_rpm, pose_pos, pose_quat = rec.saturated, rec.clip_rpm, rec.pose_pos, rec.pose_quat
    xpos, xquat = rec.xpos_view, rec.xquat_view  # views when the bodies are contiguous, else None
    own_clip = hasattr(commander, "rotor_range_rpm")  # the commander clips and drives the ESCs itself
    lo, hi = getattr(commander, "rotor_range_rpm", (rig.rotors.omega_min_rpm, rig.rotors.omega_max_rpm))
    wire = getattr(commander, "sensor_wire", None)
    if wire is not None:
        wire(np.zeros(n, dtype=np.uint8) if hooks is None or hooks.schedule.wire is None else hooks.schedule.wire)
    rotor_dof, quad, pitch_limit = np.asarray(rig.rotor_dof_adr), rig.quad_body, math.radians(PITCH_LIMIT_DEG)
    rotor_qvel = _contiguous_view(data.qvel, rig.rotor_dof_adr)  # rotor speeds [rad/s], or None
    ctrl, thrust_act, drag_act, spin_act = data.ctrl, rig.thrust_act, rig.drag_act, rig.spin_act
    # the curves' ctrl (Omega / W0)^n and ^n_d of the rotor speed, which follows the command (W
    # [rpm]) through the lag (twin.rotors): Omega <- W + (Omega - W) keep each physics step, in
    # units of W0 (rpm * rpm_to_w0)
    rpm_to_w0, thrust_n = 1.0 / (RPM_PER_RAD_S * rig.rotors.ref_speed_rad_s), rig.rotors.thrust_exponent
    drag_n, curves = rig.rotors.drag_exponent, rotors.actuator_ctrl
    keep = rotors.keep_factor(rig.rotors.tau_s, rig.timestep_s)
    speed = [v * rpm_to_w0 for v in held]  # the rotors' speed [W0]
    warn_count = data.warning.number  # a view: every mjtWarning, not only BADQACC
    live = None if observer is None else LiveRows(
        rig, plan, t, state, measured, ref, omega_cmd, omega_act, torque_cmd, torque_dist, rotor_dist, saturated,
        clip_rpm, pose_pos, pose_quat)
    pending = list(held)

    def fail(k: int, reason: str, kind: type = DivergedRun, quantity: str = "") -> DivergedRun | InterruptedRun:
        t_fail, traj = k * dt_tick, rec.trajectory(k, hooks)
        return DivergedRun(t_fail, reason, traj, quantity) if kind is DivergedRun else kind(t_fail, reason, traj)

    for k in range(n):
        if should_stop is not None and should_stop():
            raise fail(k, "stop requested", InterruptedRun)
        if model_hook is not None:  # fault stage 1: model edits at window edges
            model_hook(k, model)
        x = attitude(rig, data)
        if not math.isfinite(sum(x.tolist())):  # Python floats: cheaper than a numpy reduction
            bad = ("phi", "theta", "psi", "p", "q", "r")[int(np.argmin(np.isfinite(x)))]
            raise fail(k, f"state {bad} is not finite", quantity=f"state {bad}")
        if abs(x[1]) > pitch_limit:
            raise fail(k, f"|pitch| = {math.degrees(abs(x[1])):.1f} deg beyond {PITCH_LIMIT_DEG} deg (gimbal lock)",
                       quantity="pitch")
        state[k] = x
        y = x + noise[k]
        if euler_output:
            y[3:] = np.add(euler_rates(x[0], x[1], x[3], x[4], x[5]), noise[k, 3:])
        y[2] = (y[2] + math.pi) % (2.0 * math.pi) - math.pi
        if ahrs_hook is not None:  # fault stage 2: the AHRS sample's faults and the sample guard
            try:
                y = ahrs_hook(k, y, noise[k])
            except faultlib.NoGoodSample as exc:
                raise fail(k, str(exc), quantity="AHRS sample") from None
        measured[k] = y
        omega_act[k] = rotor_qvel if rotor_qvel is not None else data.qvel[rotor_dof]
        if pose_pos is not None and pose_quat is not None:  # (both or neither)
            pose_pos[k], pose_quat[k] = (xpos, xquat) if xpos is not None else rec.poses_now()

        cmd, u = commander.command(k, y, ref[k])
        torque_cmd[k] = u
        # per-tick work on 4 floats is cheaper in Python than in numpy
        cmd = (cmd + rotor_dist[k]).tolist() if has_rotor_dist else cmd.tolist()
        if not math.isfinite(sum(cmd)):  # checked before anything reaches data.ctrl
            reason, quantity = _non_finite_command(u, cmd)
            raise fail(k, reason, quantity=quantity)
        clipped = [lo if v < lo else hi if v > hi else v for v in cmd]
        if clipped != cmd:
            saturated[k] = True
            clip_rpm[k] = max(abs(a - b) for a, b in zip(cmd, clipped))
        if own_clip and commander.clip_rpm > 0.0:  # type: ignore[attr-defined]
            saturated[k] = True
            clip_rpm[k] = max(clip_rpm[k], commander.clip_rpm)  # type: ignore[attr-defined]
        if command_hook is not None:  # fault stage 3: delay, tighter ESC range, stuck rotor
            held, cut = command_hook(k, clipped)
            if cut is not None:
                saturated[k] = True
                clip_rpm[k] = max(clip_rpm[k], cut)
        elif delayed:
            held, pending = pending, clipped
        else:
            held = clipped
        omega_cmd[k] = held
        for i in range(4):
            ctrl[spin_act[i]] = held[i] / RPM_PER_RAD_S
        if has_torque_dist:
            data.xfrc_applied[quad, 3:] = data.xmat[quad].reshape(3, 3) @ torque_dist[k]
        target = [v * rpm_to_w0 for v in held]
        if keep == 0.0:  # no lag: the speed is the command for the whole tick
            for i in range(4):
                ctrl[thrust_act[i]], ctrl[drag_act[i]] = curves(target[i], thrust_n, drag_n)
            speed = target
            mujoco.mj_step(model, data, nstep)
        else:
            for _ in range(nstep):  # each step's thrust and drag from the speed at its start
                for i in range(4):
                    ctrl[thrust_act[i]], ctrl[drag_act[i]] = curves(speed[i], thrust_n, drag_n)
                mujoco.mj_step(model, data)
                speed = [w + (v - w) * keep for v, w in zip(speed, target)]
        if np.count_nonzero(warn_count):  # cheaper than warn_count.any()
            reason, quantity = _warning(model, data.warning)
            raise fail(k + 1, reason, quantity=quantity)
        if observer is not None and live is not None:  # (live exists when observer does)
            observer(k + 1, live)
    traj = rec.trajectory(n, hooks)
    for e in traj.faults:
        if not e.took_effect:
            raise faultlib.IneffectiveFault(e, traj)
    return traj


def _contiguous_view(array: np.ndarray, rows) -> np.ndarray | None:
    """array[rows] as a view (cheaper per tick than fancy indexing) when the rows are consecutive, else None."""
    rows = [int(i) for i in rows]
    if rows and rows == list(range(rows[0], rows[0] + len(rows))):
        return array[rows[0]:rows[0] + len(rows)]
    return None


class _Records:
    """One run's inputs per tick and its preallocated output rows (the loop writes row k at tick k).

    Args:
        rig: the variant.
        plan: the run plan.
        model: the model the run steps (for the recorded bodies' ids).
        data: the run's MjData (pose views into it).
        n: ticks.
    """

    def __init__(self, rig: Rig, plan: RunPlan, model: mujoco.MjModel, data: mujoco.MjData, n: int) -> None:
        self.rig, self.plan, self.data = rig, plan, data
        self.t_s = np.arange(n) * (1.0 / plan.rate_hz)  # as simulate's dt_tick
        self.ref = plan.setpoint.evaluate_rad(self.t_s)
        self.noise = plan.ahrs.noise(n, np.random.default_rng(plan.seed))
        self.rotor_dist = rotor_disturbance_rpm(plan.rotor_steps, self.t_s)
        self.torque_dist = torque_disturbance_nm(plan.torque_pulses, self.t_s)
        self.state, self.measured = np.empty((n, 6)), np.empty((n, 6))
        self.omega_cmd, self.omega_act, self.torque_cmd = np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 3))
        self.saturated, self.clip_rpm = np.zeros(n, dtype=bool), np.zeros(n)
        self.body_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) for name in RECORDED_BODIES]
        self.xpos_view = _contiguous_view(data.xpos, self.body_ids)
        self.xquat_view = _contiguous_view(data.xquat, self.body_ids)
        nb = len(RECORDED_BODIES)
        self.pose_pos: np.ndarray | None = np.empty((n, nb, 3)) if plan.record_poses else None
        self.pose_quat: np.ndarray | None = np.empty((n, nb, 4)) if plan.record_poses else None

    def poses_now(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (7, 3) [m] and quaternions (7, 4) of RECORDED_BODIES now (bodies not contiguous)."""
        return self.data.xpos[self.body_ids], self.data.xquat[self.body_ids]

    def trajectory(self, k: int, hooks: faultlib.FaultHooks | None) -> Trajectory:
        """The first k rows as a Trajectory (the actual rotor speeds turned into rpm in place)."""
        self.omega_act[:k] *= RPM_PER_RAD_S
        ahrs = None if hooks is None else hooks.ahrs
        command = None if hooks is None else hooks.command
        effects = () if hooks is None else hooks.effects(self.t_s, self.state[:k], self.measured, self.omega_cmd, k,
                                                         self.rig.rotors)
        poses = (None if self.pose_pos is None or self.pose_quat is None  # (both or neither)
                 else np.concatenate([self.pose_pos[:k], self.pose_quat[:k]], axis=2))
        return Trajectory(self.t_s[:k], self.state[:k], self.measured[:k], self.ref[:k], self.omega_cmd[:k],
                          self.omega_act[:k], self.torque_cmd[:k], self.torque_dist[:k], self.rotor_dist[:k],
                          self.saturated[:k], poses, self.plan.rate_hz,
                          None if ahrs is None else ahrs.raw[:k], None if ahrs is None else ahrs.rejected[:k],
                          None if command is None else command.requested(k), effects, self.clip_rpm[:k])


_WARNING_TEXT = {
    "INERTIA": "a body's inertia is not positive definite or violates the triangle inequality",
    "CONTACTFULL": "the contact buffer is full",
    "CNSTRFULL": "the constraint buffer is full (model memory too small)",
    "BADQPOS": "a NaN, Inf or huge joint position",
    "BADQVEL": "a NaN, Inf or huge joint velocity",
    "BADQACC": "a NaN, Inf or huge acceleration",
    "BADCTRL": "a NaN, Inf or huge control",
}


def _warning(model: mujoco.MjModel, warn) -> tuple[str, str]:
    """The first MuJoCo warning raised, as (reason, quantity)."""
    for label, w in mujoco.mjtWarning.__members__.items():
        if w == mujoco.mjtWarning.mjNWARNING or not warn[int(w)].number:
            continue
        name = label.removeprefix("mjWARN_")
        info = int(warn[int(w)].lastinfo)
        where = ""
        if name in ("BADQPOS", "BADQVEL", "BADQACC") and 0 <= info < model.nv:
            where = f" of joint {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(model.dof_jntid[info]))}"
        elif name == "BADCTRL" and 0 <= info < model.nu:
            where = f" of actuator {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, info)}"
        text = _WARNING_TEXT.get(name, "a warning")
        return (f"MuJoCo warning {name}: {text}{where} (MuJoCo resets or goes on; the run stops instead)",
                f"MuJoCo warning {name}")
    return "MuJoCo warning (unknown)", "MuJoCo warning"


def _non_finite_command(u, cmd: list[float]) -> tuple[str, str]:
    """Which command was not finite first: a body torque, else a rotor speed; (reason, quantity)."""
    u = np.asarray(u, dtype=float).reshape(-1)
    for i, name in enumerate(("L", "M", "N")[:len(u)]):
        if not math.isfinite(u[i]):
            return f"torque command {name} = {u[i]} is not finite (rotor commands {cmd})", f"torque command {name}"
    for i, v in enumerate(cmd):
        if not math.isfinite(v):
            return f"rotor command {i + 1} = {v} is not finite (rotor commands {cmd})", f"rotor command {i + 1}"
    return f"rotor command {cmd} is not finite", "rotor command"


class Playback:
    """Open-loop commander that plays a table of rotor commands, one row per tick.

    Args:
        omega_rpm: (n, 4) rotor speed commands [rpm]; the last row is held past its end.
    """

    def __init__(self, omega_rpm: ArrayLike) -> None:
        table = np.asarray(omega_rpm, dtype=float)
        if table.ndim != 2 or table.shape[1] != 4 or len(table) == 0 or not np.all(np.isfinite(table)):
            raise InputError("omega_rpm", "a non-empty (n, 4) table of finite rotor speeds [rpm]", table.shape)
        self._table = table
        self._zero = np.zeros(3)

    def reset(self) -> None:
        """Nothing to reset: playback is stateless."""

    def command(self, k: int, y: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row k of the table (the last row after the end)."""
        return self._table[min(k, len(self._table) - 1)], self._zero

