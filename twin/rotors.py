"""The rotor model: each rotor's speed follows its command through a first-order lag (the ESC and
the motor), and its thrust and yaw drag follow from that speed.

MuJoCo integrates the speed itself: each rotor's spin joint is driven by a velocity servo, which
implicitfast integrates as Omega_{k+1} = (Omega_k + g W) / (1 + g) over a step h at the command W,
g = h kv / I_rotor.  Its gain is kv = I_rotor (e^(h / tau) - 1) / h (`twin.calibration.set_motor_tau`),
so that 1 / (1 + g) = e^(-h / tau): the exact lag of a held command, whatever the physics step (the
plain kv = I_rotor / tau would lag by tau + h / 2, and a lag fitted at one step would mean another
at the next).  The thrust and drag actuators have no dynamics of
their own (MuJoCo cannot raise a lagged state to a power): their controls are (Omega / W0)^n and
(Omega / W0)^n_d of the speed at the start of each physics step, so thrust k (Omega / W0)^n lags
as a motor does (on its speed), not as a first-order filter on the thrust.  This module is that
rule, once, for the closed loop (`twin.loop`) and the replays of identification
(`identification.replay`); with tau = 0 the speed is the command.
"""

from __future__ import annotations

import math

import numpy as np


def actuator_ctrl(speed_w0, thrust_exponent: float, drag_exponent: float):
    """The thrust and drag actuators' controls at a rotor speed in units of the reference speed
    W0 (a float or an array): ((Omega / W0)^n, (Omega / W0)^n_d); the actuators' gains are the
    thrust [N] and drag torque [N m] at W0.  The loop, the steady state (`model.RotorConstants`)
    and the replays call it; the tuner's compiled fast model (`tuning/fastloop.py`) states it
    again in numba, held to MuJoCo by tests/test_tune.py."""
    return speed_w0 ** thrust_exponent, speed_w0 ** drag_exponent


def keep_factor(tau_s: float, timestep_s: float) -> float:
    """The share of the speed's distance to its command kept over one step: e^(-h / tau) (MuJoCo's
    implicit velocity servo with the gain of `twin.calibration.set_motor_tau`), 0 without a lag."""
    return math.exp(-timestep_s / tau_s) if tau_s > 0 else 0.0


def speeds(start_rad_s: np.ndarray, commands_rad_s: np.ndarray, tau_s: float, timestep_s: float) -> np.ndarray:
    """The rotor speeds at the start of each step (nstep, 4) [rad/s], from the speeds at the first
    step's start (4,) and the command held over each step (nstep, 4)."""
    return _recursion(start_rad_s, commands_rad_s, keep_factor(tau_s, timestep_s))


def _recursion(start: np.ndarray, commands: np.ndarray, keep: float) -> np.ndarray:
    """x[0] = start, x[k + 1] = keep x[k] + (1 - keep) u[k]: x at the start of each step (n, 4)."""
    commands = np.asarray(commands, dtype=float)
    if keep == 0.0:
        return commands.copy()
    start = np.asarray(start, dtype=float)
    if len(commands) == 0:
        return np.zeros((0,) + start.shape)
    from scipy.signal import lfilter  # replays' dependency: scipy.signal takes ~1 s to import

    nxt = lfilter([1.0 - keep], [1.0, -keep], commands, axis=0, zi=(keep * start)[None])[0]
    return np.vstack([start[None], nxt[:-1]])


def at_rows(start_rad_s: np.ndarray, row_commands_rad_s: np.ndarray, steps_per_row: int, tau_s: float,
            timestep_s: float) -> np.ndarray:
    """The speeds at the start of each row (rows + 1, 4) [rad/s], each row's command held over its
    `steps_per_row` physics steps (`speeds` sampled at the rows, without stepping through them)."""
    keep = keep_factor(tau_s, timestep_s) ** steps_per_row
    cmds = np.asarray(row_commands_rad_s, dtype=float)
    return _recursion(start_rad_s, np.vstack([cmds, cmds[-1:]]) if len(cmds) else cmds, keep)


def after(start_rad_s: np.ndarray, command_rad_s: np.ndarray, steps: int, tau_s: float,
          timestep_s: float) -> np.ndarray:
    """The speeds (4,) after `steps` steps at one held command (4,) [rad/s]."""
    keep = keep_factor(tau_s, timestep_s) ** steps
    return np.asarray(command_rad_s, dtype=float) + (np.asarray(start_rad_s, dtype=float) - command_rad_s) * keep
