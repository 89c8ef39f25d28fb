"""MuJoCo replays of log windows: the twin itself, open loop, on the logged rotor commands.

Each candidate rig (`RigParameters`) is applied to the MjSpec and compiled once per set of free
axes (a locked axis is welded at its reading at the window's start); `mujoco.rollout` then
replays every window from its measured state:

- the angles at the start row and the Euler rates (the gimbal's hinge velocities) of a local
  quadratic over the rows around it (`windows.start_rates`);
- the rotor commands of every row, held for the row's duration (the rig's zero-order hold);
- the rotor speeds at the start, computed from the command history with the candidate's lag
  (`twin.rotors`, the rule the closed loop uses; each step's thrust and drag from its speed):
  from motors-on, where the rotors start at rest, when the log has a motors-on time
  after its first row; else from the first row at the steady state of its command (`start_speeds`).

A candidate that makes MuJoCo diverge (MuJoCo resets the replay) is nan from that row on, and
MuJoCo's warning stays off the terminal and out of MUJOCO_LOG.TXT.
"""

from __future__ import annotations

import contextlib
import copy
import math
import threading
import warnings
from collections.abc import Iterator, Sequence

import mujoco
import mujoco.rollout
import numpy as np

from quad3dof.identification.windows import Window
from quad3dof.twin import calibration, model, rotors
from quad3dof.twin.calibration import RigParameters
from quad3dof.core.errors import InputError
from quad3dof.twin.units import RAD_S_PER_RPM
from quad3dof.twin.variants import AXES

STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: the simulated clock at a replay's first row [s]: not 0, so that MuJoCo's reset of a diverged
#: replay (time back to 0, then one step) is told from the replay's own first step
CLOCK0_S = 1.0
#: how MuJoCo's warnings of a diverged simulation begin (mj_checkPos / Vel / Acc)
DIVERGENCE_WARNING = "Nan, Inf or huge value"
#: one thread at a time installs MuJoCo's process-wide warning handler
_WARNING_HANDLER = threading.Lock()
#: a log whose motors-on time is this much after its first row starts its rotors at rest there [s]
MOTORS_ON_AFTER_S = 1e-6


def steps_per_row(log_dt_s: float, timestep_s: float) -> int:
    """Physics steps per log row.

    Raises:
        InputError: the step does not divide the row spacing (field "timestep_s").
    """
    n = log_dt_s / timestep_s
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
        raise InputError("timestep_s", f"a physics step that divides the log's row spacing {log_dt_s:g} s",
                         timestep_s)
    return int(round(n))


def start_speeds(w: Window, p: RigParameters, timestep_s: float) -> np.ndarray:
    """The rotors' speed (4,) [rad/s] at the window's first row, from the log's commands since
    motors-on (see the module docstring), each row's command held over its physics steps
    (`twin.rotors`)."""
    lg = w.log
    if lg.omega_rpm is None:
        raise InputError(lg.source, "rotor commands to replay", "a log without them")
    cmd = lg.omega_rpm * RAD_S_PER_RPM
    first = int(np.searchsorted(lg.t_s, lg.motors_on_s - 1e-9))
    at_rest = lg.motors_on_s > lg.t_s[0] + MOTORS_ON_AFTER_S
    if w.start < first or (at_rest and w.start == first):
        return np.zeros(4)
    sp = np.zeros(4) if at_rest else cmd[first].copy()
    k = steps_per_row(lg.sample_time_s, timestep_s)
    if w.start == first:
        return sp
    return rotors.at_rows(sp, cmd[first:w.start], k, p.motor_tau_s, timestep_s)[w.start - first]


def _compiled(p: RigParameters, free: tuple[str, ...], timestep_s: float) -> mujoco.MjModel:
    spec = model.build_spec("handbook", free=free, parameters=p)[0]
    calibration.set_timestep(spec, timestep_s)
    return spec.compile()


#: the locked axes whose angle changes the dynamics: a locked yaw turns the whole rig about the
#: vertical, along gravity, and changes nothing (a replay need not weld it at its reading)
WELDED_AXES = ("roll", "pitch")


def _weld(m: mujoco.MjModel, bodies: Sequence[tuple[int, int, tuple[float, ...]]], attitude0: np.ndarray) -> None:
    """Each locked roll or pitch of m welded at its angle, in place (the bodies' rest quaternion is
    the identity): bodies are (axis index, body id, hinge axis)."""
    for j, body, ax in bodies:
        half = 0.5 * float(attitude0[j])
        m.body_quat[body] = [math.cos(half)] + [math.sin(half) * v for v in ax]


def welded(m0: mujoco.MjModel, rig: model.Rig, attitude0: np.ndarray) -> mujoco.MjModel:
    """A copy of m0 with each locked roll or pitch welded at its angle (m0 itself when none is)."""
    bodies = [(j, mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_BODY, model.LOCKED_BODY[axis][0]),
               model.LOCKED_BODY[axis][1]) for j, axis in enumerate(AXES)
              if axis in WELDED_AXES and rig.qpos_adr[j] < 0 and attitude0[j]]
    if not bodies:
        return m0
    m = copy.copy(m0)
    _weld(m, bodies, attitude0)
    return m


def simulate(windows: Sequence[Window], candidates: Sequence[RigParameters], timestep_s: float,
             nthread: int = 2) -> list[list[np.ndarray]]:
    """The twin's angles over each window for each candidate: out[c][w] is (rows, 3) [rad] at the
    window's rows (row 0: the measured start; locked axes at their reading).

    One compiled model per candidate and set of free axes; the windows are replayed one after the
    other, every candidate's in one `mujoco.rollout` call, with the locked axes welded in place at
    the window's reading (no model copies)."""
    out: list[list[np.ndarray]] = [[np.empty(0)] * len(windows) for _ in candidates]
    for w in windows:
        if w.log.omega_rpm is None:
            raise InputError(w.log.source, "rotor commands to replay", "a log without them")
    patterns = sorted({w.log.free for w in windows}, key=lambda f: (len(f), [AXES.index(a) for a in f]))
    for free in patterns:
        idx = [i for i, w in enumerate(windows) if w.log.free == free]
        models = [_compiled(p, free, timestep_s) for p in candidates]
        rig = model.rig_from_model(models[0], "identified", free)  # the pattern's indices, every candidate's
        bodies = [(j, mujoco.mj_name2id(models[0], mujoco.mjtObj.mjOBJ_BODY, model.LOCKED_BODY[axis][0]),
                   model.LOCKED_BODY[axis][1]) for j, axis in enumerate(AXES)
                  if axis in WELDED_AXES and rig.qpos_adr[j] < 0]
        datas = [mujoco.MjData(models[0]) for _ in range(max(1, nthread))]
        d = datas[0]
        w0 = rig.rotors.ref_speed_rad_s
        for i in idx:
            w = windows[i]
            every = steps_per_row(w.log.sample_time_s, timestep_s)
            nstep = every * (w.rows - 1)
            if nstep < 1:
                for c in range(len(candidates)):
                    out[c][i] = np.tile(w.attitude0, (w.rows, 1))
                continue
            rows = np.asarray(w.log.omega_rpm)[w.start:w.stop] * RAD_S_PER_RPM  # (checked above)
            held = np.repeat(rows[:-1], every, axis=0)
            # the rotor speeds of a window depend on the candidates' lag alone: once per lag
            speeds: dict[float, tuple[np.ndarray, np.ndarray]] = {}
            states, ctrls = [], []
            for c, p in enumerate(candidates):
                m = models[c]
                _weld(m, bodies, w.attitude0)
                mujoco.mj_resetData(m, d)
                d.time = CLOCK0_S
                for j in range(3):
                    if rig.qpos_adr[j] >= 0:
                        d.qpos[rig.qpos_adr[j]] = w.attitude0[j]
                        d.qvel[rig.dof_adr[j]] = w.euler_rates0[j]
                if p.motor_tau_s not in speeds:
                    spin = start_speeds(w, p, timestep_s)
                    speeds[p.motor_tau_s] = (spin, rotors.speeds(spin, held, p.motor_tau_s, timestep_s))
                spin, v = speeds[p.motor_tau_s]  # v: each step's rotor speed
                for r in range(4):
                    d.qvel[rig.rotor_dof_adr[r]] = spin[r]
                state = np.empty(mujoco.mj_stateSize(m, STATE))
                mujoco.mj_getState(m, d, state, STATE)
                u = np.zeros((nstep, m.nu))
                u[:, list(rig.thrust_act)], u[:, list(rig.drag_act)] = rotors.actuator_ctrl(
                    v / w0, p.thrust_exponent, p.drag_exponent)
                u[:, list(rig.spin_act)] = held
                states.append(state)
                ctrls.append(u)
            with divergence_warnings():
                st, _ = mujoco.rollout.rollout(models, datas, np.array(states), np.array(ctrls),
                                               initial_warmstart=np.zeros((len(models), models[0].nv)))
            clock = CLOCK0_S + np.arange(1, nstep + 1) * timestep_s
            diverged = np.abs(st[:, :, 0] - clock[None]) > 0.5 * timestep_s
            for c in range(len(candidates)):
                q = np.tile(w.attitude0, (w.rows, 1))
                for j in range(3):
                    if rig.qpos_adr[j] >= 0:  # the state is (time, qpos, qvel, act, ...)
                        q[1:, j] = st[c, every - 1::every, 1 + rig.qpos_adr[j]][:w.rows - 1]
                bad = diverged[c, every - 1::every][:w.rows - 1]
                if bad.any():
                    q[1 + int(np.argmax(bad)):] = np.nan
                out[c][i] = q
    return out


@contextlib.contextmanager
def divergence_warnings() -> Iterator[None]:
    """MuJoCo's divergence warnings ("Nan, Inf or huge value in ...": a candidate far from the
    optimum) kept from the terminal and from MUJOCO_LOG.TXT while candidates are replayed;
    `simulate` marks such a replay nan.  Any other MuJoCo warning is passed on as a Python
    warning.  The handler is process-wide, so one thread at a time holds it; the previous handler
    is put back."""
    with _WARNING_HANDLER:
        previous = mujoco.get_mju_user_warning()
        caught: list[str] = []
        mujoco.set_mju_user_warning(caught.append)
        try:
            yield
        finally:
            mujoco.set_mju_user_warning(previous)
    for text in dict.fromkeys(caught):
        if not text.startswith(DIVERGENCE_WARNING):
            warnings.warn(f"MuJoCo: {text}", RuntimeWarning, stacklevel=3)
