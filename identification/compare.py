"""The twin against rig logs: open-loop replays of their windows, closed-loop re-runs through the
rig's own controller chain.

Open loop: each log's window (`identification.windows`, the rule the fit uses) is replayed by
MuJoCo from its measured state on the logged rotor commands (`identification.replay`) and scored
over the whole window.

Closed loop: each log is re-run from the row where its motors start, never simulating the rig
before it: the rig's chain (`control.rig_chain`) is first fed the logged measurements of
the rows before motors-on (its integrators hold what the rig's held: several ran while the motors
were off), then the twin starts at the logged attitude and Euler rates of the motors-on row (the
rig at rest there, as the log shows it) with its rotors at rest, and the chain closes the loop on
the twin's AHRS (Euler rates with the log's gyro bias, like the UM7).  The score covers the rows
from motors-on to the log's end.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from quad3dof.control import rig_chain
from quad3dof.identification import bands as bands_lib, fit, replay, windows
from quad3dof.identification.scores import LogScore
from quad3dof.twin import calibration, kinematics, loop, model, response
from quad3dof.twin.ahrs import AhrsConfig
from quad3dof.twin.calibration import Calibration
from quad3dof.core.errors import InputError
from quad3dof.twin.logio import Log
from quad3dof.twin.model import AXES
from quad3dof.twin.schedule import Setpoint


@dataclasses.dataclass(frozen=True)
class Skipped:
    """A log left out, and why."""

    path: str
    reason: str


@dataclasses.dataclass(frozen=True)
class OpenLoopComparison:
    """Open-loop replays of logs' windows on the twin.

    Attributes:
        windows: the windows replayed; scores: each whole window's score; predictions: the twin's
            angles over each window (rows, 3) [rad].
        skipped: the logs left out, and why.
        bands: each window's 90 % prediction band (low, high), each (rows, 3) [rad], from the rig
            file's posterior (`bands`; empty: the file has none).
        band_coverage_90: per window and free axis, the fraction of the log's samples in its band.
    """

    windows: tuple[windows.Window, ...]
    scores: tuple[LogScore, ...]
    predictions: tuple[np.ndarray, ...]
    skipped: tuple[Skipped, ...] = ()
    bands: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    band_coverage_90: tuple[dict[str, float], ...] = ()


def open_loop(logs: Sequence[Log], twin: Calibration, posterior: bands_lib.Posterior | None = None,
              seed: int = bands_lib.SEED) -> OpenLoopComparison:
    """Replay every log's window on the identified twin (see the module docstring); with the fit's
    posterior, also an ensemble of twins drawn from it (`bands`, seeded), for each window's band.

    Raises:
        InputError: no log has a window to replay (its file and why).
    """
    wins: list[windows.Window] = []
    skipped: list[Skipped] = []
    for lg in logs:
        w = windows.select(lg) if lg.omega_rpm is not None else None
        if w is None:
            skipped.append(Skipped(lg.source, "no rotor commands" if lg.omega_rpm is None else
                                   f"no free motion (it never leaves its stop, or moves less than "
                                   f"{windows.EXCURSION_DEG:g} deg)"))
        else:
            wins.append(w)
    if not wins:
        raise InputError(skipped[0].path, "a log with free motion to replay", skipped[0].reason)
    preds = replay.simulate(wins, [twin.parameters], twin.timestep_s)[0]
    sc = tuple(LogScore.of(w.log, slice(w.start, w.stop), q) for w, q in zip(wins, preds))
    if posterior is None:
        return OpenLoopComparison(tuple(wins), sc, tuple(preds), tuple(skipped))
    bs, cover = ensemble_bands(wins, twin.parameters, twin.timestep_s, posterior, seed)
    return OpenLoopComparison(tuple(wins), sc, tuple(preds), tuple(skipped), bs, cover)


def ensemble_bands(wins: Sequence[windows.Window], p: calibration.RigParameters, timestep_s: float,
                   posterior: bands_lib.Posterior, seed: int = bands_lib.SEED
                   ) -> tuple[tuple[tuple[np.ndarray, np.ndarray], ...], tuple[dict[str, float], ...]]:
    """Each window's 90 % band from an ensemble of twins drawn from the posterior about p and
    replayed (`bands.draws`, seeded), and per free axis the fraction of the log's samples in it."""
    ensemble = bands_lib.draws(p, posterior, fit.handbook_prior(), seed=seed)
    runs = replay.simulate(wins, ensemble, timestep_s)
    bs = tuple(bands_lib.band([r[i] for r in runs]) for i in range(len(wins)))
    cover = tuple(bands_lib.axis_coverage(w.log.attitude[w.start:w.stop], lo, hi, w.log.free)
                  for w, (lo, hi) in zip(wins, bs))
    return bs, cover


@dataclasses.dataclass(frozen=True)
class ClosedLoopScore:
    """A closed-loop log re-run on the twin through the rig's chain, scored from motors-on.

    Attributes:
        score: fit, RMSE and peak error of the twin's angles against the log's.
        status: "completed" or "diverged: ..." (the run's end).
        rms_log_deg: RMS of the logged angle per free axis [deg].
        rms_twin_deg: RMS of the twin's angle per free axis [deg].
        response: per free axis, the closed-loop measures of the log and of the twin against the
            log's set-point ("log", "twin": `twin.response.AxisResponse`; steps, offset, limit cycle).
    """

    score: LogScore
    status: str
    rms_log_deg: dict[str, float]
    rms_twin_deg: dict[str, float]
    response: dict[str, dict[str, response.AxisResponse]] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class ClosedLoopRun:
    """A closed-loop log's re-run, for a recording.

    Attributes:
        log: the log.
        first_row: the log's row the re-run starts at (motors-on).
        trajectory: the twin's run from that row (shorter when it diverged).
    """

    log: Log
    first_row: int
    trajectory: loop.Trajectory


def physics_step_for(period_s: float, timestep_s: float) -> float:
    """The largest physics step <= timestep_s [s] that divides the control period [s]."""
    n = math.ceil(period_s / timestep_s - 1e-9)
    return period_s / n


#: a closed-loop re-run's commander from the log and its rig chain (twin.loop.Commander), or why there is none
CommanderFactory = Callable[[Log, rig_chain.RigChain], "loop.Commander | str"]


def motors_on_row(lg: Log) -> int:
    """The first row at or after the log's motors-on time."""
    return min(int(np.searchsorted(lg.t_s, lg.motors_on_s - 1e-9)), len(lg.t_s) - 1)


def closed_loop_runs(logs: Sequence[Log], twin: Calibration | None = None, variant: str = "nominal",
                     commander_factory: CommanderFactory | None = None
                     ) -> tuple[list[ClosedLoopScore], list[Skipped], list[ClosedLoopRun]]:
    """Re-run closed-loop rig logs on the twin with the rig's own controller chain (see the module
    docstring).

    Args:
        twin: an identified rig (a rig file's `Calibration`), or None for the named variant.
        variant: the twin when there is no rig file (`nominal`, the shipped identified rig).
        commander_factory: makes each log's commander from its rig chain (e.g. the chain exported
            as C: cli's `compare --impl`), or gives the reason it cannot; such a log is listed in
            `skipped` with that reason (None: the rig chain runs).

    Returns:
        (scores, skipped, runs): one score per re-run log; the logs that could not be re-run, with
        why; the re-runs (for a recording), in the order of the scores.
    """
    scores: list[ClosedLoopScore] = []
    skipped: list[Skipped] = []
    runs: list[ClosedLoopRun] = []
    for lg in logs:
        why = rig_chain.supported(lg.description)
        if why is not None or lg.description is None:  # (supported() refuses a log without a description)
            skipped.append(Skipped(lg.source, why or "no [log.controller] description"))
            continue
        desc = lg.description
        chain = rig_chain.RigChain(desc, lg.sample_time_s, lg.motors_on_s - lg.t_s[0])
        made = chain if commander_factory is None else commander_factory(lg, chain)
        if isinstance(made, str):
            skipped.append(Skipped(lg.source, made))
            continue
        if twin is not None:
            spec = model.build_spec("handbook", free=lg.free)[0]
            twin.apply(spec)
        else:
            spec = model.build_spec(variant, free=lg.free)[0]
        rate = 1.0 / lg.sample_time_s
        # a row spacing the physics step does not divide (data_film_1: 22.5 ms) gets the
        # largest physics step below the model's that does (22.5 / 23 = 0.978 ms)
        calibration.set_timestep(spec, physics_step_for(lg.sample_time_s, spec.option.timestep))
        rig = model.rig_from_model(spec.compile(), "identified" if twin is not None else variant, tuple(lg.free))
        try:
            loop.steps_per_tick(rig.timestep_s, rate)
        except InputError as exc:
            skipped.append(Skipped(lg.source, f"its row spacing {lg.sample_time_s:g} s: {exc}"))
            continue
        k_on = motors_on_row(lg)
        ref = rig_chain.reference_rad(desc, lg.t_s)
        euler = lg.rates if lg.rate_kind == "euler_rates" else kinematics.euler_rates_rows(lg.attitude, lg.rates)
        measured = np.hstack([lg.attitude, euler + lg.rate_bias])  # what the rig's AHRS gave its chain
        measured[:, 2] = (measured[:, 2] + math.pi) % (2.0 * math.pi) - math.pi  # yaw wrapped, as the AHRS
        commander = _FromRow(made, ref, k_on, measured)
        plan = _rerun_plan(lg, rig, k_on, euler)
        try:
            traj = loop.simulate(rig, plan, commander)
            status = "completed"
        except loop.DivergedRun as exc:
            traj, status = exc.trajectory, f"diverged: {exc.reason}"
        m = len(traj.t_s)
        sel = np.zeros(len(lg.t_s), dtype=bool)
        sel[k_on:k_on + m] = True
        cols = [j for j, a in enumerate(AXES) if a in lg.free]
        twin_q = traj.state[:m]
        scores.append(ClosedLoopScore(
            LogScore.of(lg, sel, twin_q), status,
            {AXES[j]: float(np.degrees(np.sqrt(np.mean(lg.attitude[sel, j] ** 2)))) for j in cols if m},
            {AXES[j]: float(np.degrees(np.sqrt(np.mean(twin_q[:, j] ** 2)))) for j in cols if m},
            _responses(lg.t_s[sel], ref[sel], lg.attitude[sel], twin_q[:, :3], cols)))
        runs.append(ClosedLoopRun(lg, k_on, traj))
    return scores, skipped, runs


def _rerun_plan(lg: Log, rig: model.Rig, k_on: int, euler: np.ndarray) -> loop.RunPlan:
    """A closed-loop re-run's plan: from the logged state at motors-on (`closed_loop_runs`) to the
    log's end, the rotors at rest, a noise-free AHRS with the log's gyro bias."""
    rate = 1.0 / lg.sample_time_s
    x0 = [math.degrees(lg.attitude[k_on, i]) if a in lg.free else 0.0 for i, a in enumerate(AXES)]
    for i, a in enumerate(AXES):  # the twin's stops: a log that starts beyond one starts on it
        lim = rig.limits_rad[i]
        if lim is not None and a in lg.free:
            x0[i] = min(max(x0[i], math.degrees(lim[0]) + 0.1), math.degrees(lim[1]) - 0.1)
    free = np.array([a in lg.free for a in AXES])
    # the body rates of the free joints' logged rates (a locked joint's rate is 0; its body
    # component need not be: pitch moving at roll != 0 has a body yaw rate)
    rates0 = np.degrees(kinematics.body_rates_rows(np.radians([x0]), np.where(free, euler[k_on], 0.0)[None]))[0]
    n = len(lg.t_s) - k_on
    return loop.RunPlan(duration_s=n / rate, rate_hz=rate, attitude0_deg=model.per_axis(x0),
                        rates0_dps=model.per_axis([float(v) for v in rates0]), omega0_rpm=(0.0, 0.0, 0.0, 0.0),
                        ahrs=AhrsConfig(angle_noise_deg=0.0, rate_noise_dps=0.0, rates="euler",
                                        rate_bias_dps=model.per_axis([float(v) for v in np.degrees(lg.rate_bias)])),
                        record_poses=False, setpoint=Setpoint())


def closed_loop_bands(logs: Sequence[Log], twin: Calibration, posterior: bands_lib.Posterior,
                      seed: int = bands_lib.SEED
                      ) -> tuple[tuple[tuple[np.ndarray, np.ndarray], ...], tuple[dict[str, float], ...]]:
    """Per re-run closed-loop log (in `closed_loop_runs`' order) the 90 % band (low, high), each (rows
    from motors-on, 3) [rad], of an ensemble of twins drawn from the posterior about the rig file's
    twin (`bands.draws`, seeded), each re-run through the rig chain from motors-on like the twin
    itself (a draw that diverges is NaN from there); and per free axis the fraction of the log's
    samples after motors-on inside it."""
    ensemble = bands_lib.draws(twin.parameters, posterior, fit.handbook_prior(), seed=seed)
    reruns = [closed_loop_runs(logs, dataclasses.replace(twin, parameters=p))[2] for p in ensemble]
    sources = [[r.log.source for r in runs] for runs in reruns]
    if any(s != sources[0] for s in sources):  # a log re-run by one draw and not another: no band
        raise InputError("closed_loop_bands", "every draw re-running the same logs", sources)
    out, bs = [], []
    for i, first in enumerate(reruns[0]):
        lg, k_on = first.log, first.first_row
        n = len(lg.t_s) - k_on
        stack = []
        for runs in reruns:
            q = np.full((n, 3), np.nan)
            m = min(n, len(runs[i].trajectory.t_s))
            q[:m] = runs[i].trajectory.state[:m, :3]
            stack.append(q)
        lo, hi = bands_lib.band(stack)
        bs.append((lo, hi))
        out.append(bands_lib.axis_coverage(lg.attitude[k_on:], lo, hi, lg.free))  # row 0: the logged state
    return tuple(bs), tuple(out)


def _responses(t_s: np.ndarray, ref_rad: np.ndarray, log_rad: np.ndarray, twin_rad: np.ndarray,
               cols: list[int]) -> dict[str, dict[str, response.AxisResponse]]:
    """The closed-loop measures of the log's and the twin's free axes against the log's set-point,
    over the scored rows (none for a run too short to measure)."""
    if len(t_s) < 4:
        return {}
    ref = np.degrees(ref_rad)
    return {AXES[j]: {"log": response.axis_response(t_s, ref[:, j], np.degrees(log_rad[:, j])),
                      "twin": response.axis_response(t_s, ref[:, j], np.degrees(twin_rad[:, j]))} for j in cols}


class _FromRow:
    """A commander warmed on the log's own measurements up to motors-on, then run from there: tick
    k of the re-run is the log's row first_row + k, with the log's set-points."""

    def __init__(self, inner, ref: np.ndarray, first_row: int, measured: np.ndarray) -> None:
        self.inner = inner
        self.ref = ref
        self.first_row = first_row
        self.measured = measured

    def reset(self) -> None:
        self.inner.reset()
        for k in range(self.first_row):  # the chain's state at motors-on, as the rig's was
            self.inner.command(k, self.measured[k], self.ref[k])

    def command(self, k, y, ref):
        row = self.first_row + k
        return self.inner.command(row, y, self.ref[min(row, len(self.ref) - 1)])
