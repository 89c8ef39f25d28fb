"""Run one scenario: build the variant, design the controller, close the loop, measure.

The CLI's `run` and the comparison both go through `run_scenario`; outputs are the
caller's business.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from quad3dof.control import designs
from quad3dof.control.base import TorqueCommander
from quad3dof.scenarios.loader import Scenario
from quad3dof.twin import loop, metrics, model
from quad3dof.core.errors import InputError
from quad3dof.twin.mixer import Mixer
from quad3dof.twin.calibration import Calibration
from quad3dof.twin.model import MODEL_PATH, Rig
from quad3dof.twin.units import rpm_to_rad_s


@dataclasses.dataclass(frozen=True)
class RunSummary:
    """A run's JSON result.

    Attributes:
        settings: what ran (scenario, variant, controller, preset, rate, duration, seed, ...).
        versions: the software that made it.
        design: the controller design's report (gains, poles, spectral radius; `quad3dof gains` adds the margins).
        metrics: the run's metrics.
        status: "passed", "failed", "diverged" or "interrupted".
        complete: the run reached its end (False after a stop request).
        failures: the criteria that failed, or the divergence.
        faults: each fault's window and the evidence that it took effect.
        diverged: where and why it diverged (None: it did not).
        recording_id: the .rrd's recording id (None: not recorded).
    """

    settings: dict
    versions: dict
    design: dict
    metrics: metrics.Metrics
    status: str
    complete: bool
    failures: list[str]
    faults: list[dict] = dataclasses.field(default_factory=list)
    diverged: dict | None = None
    recording_id: str | None = None


@dataclasses.dataclass(frozen=True)
class RunResult:
    """Attributes:
        rig: the variant that ran.
        trajectory: the run (up to the failure when it diverged).
        summary: settings, design, metrics, status, failures (JSON-ready).
        status: "passed", "failed", "diverged" or "interrupted" (should_stop said so; the
            trajectory and metrics cover the run up to there, summary.complete is False).
    """

    rig: Rig
    trajectory: loop.Trajectory
    summary: RunSummary
    status: str


def game_weights(rig: Rig) -> metrics.GameWeights:
    """Eq. (21) weights for every controller's summary: Table 8 (3-state), R = 1, R_d = 1.2764."""
    dm = designs.design_model(rig)
    return metrics.GameWeights(q=tuple(designs.table8_3state(a) for a in ("roll", "pitch", "yaw")), r=1.0,
                               r_d=designs.TABLE8_RD, input_matrix=dm.gamma.input_matrix)


def disturbance_torque(rig: Rig, traj: loop.Trajectory) -> np.ndarray:
    """Body torque of all disturbances (n, 3) [N m]: the torque pulses plus what the rotor-speed
    steps add to the commands (through the mixer's torque map)."""
    if not np.any(traj.rotor_dist_rpm):
        return traj.torque_dist_nm
    mx = Mixer(rig.rotors)
    sent = traj.omega_cmd_rpm
    without = np.clip(sent - traj.rotor_dist_rpm, rig.rotors.omega_min_rpm, rig.rotors.omega_max_rpm)
    om_s, om_w = rpm_to_rad_s(sent), rpm_to_rad_s(without)
    return traj.torque_dist_nm + (om_s**2 - om_w**2) @ mx.torque_matrix.T


#: the longest run (controller ticks): 55 h at 50 Hz, ~2 GB of trajectory; a longer --duration
#: is a typo, not a run (1e308 s overflowed the tick count)
MAX_TICKS = 10_000_000


def run_scenario(sc: Scenario, *, variant: str | None = None, controller: str | None = None, preset: str = "twin",
                 gammas: str = "model", plan_changes: dict | None = None, model_path=MODEL_PATH,
                 versions: dict | None = None, warn=sys.stderr,
                 perturbation: model.Perturbation | None = None, units: str = "acceleration",
                 weights=None, should_stop=None, observer=None,
                 calibration: Calibration | None = None, commander=None) -> RunResult:
    """Run a scenario with optional overrides (variant, controller, plan fields).

    With a perturbation, the rig that runs is perturbed and the controller is designed for
    the unperturbed variant (model error, as on a real rig).  `should_stop` is passed to
    loop.simulate (asked every tick; True ends the run as "interrupted"), and so is `observer`
    (called every tick with the rows so far, e.g. to stream them to a viewer).  With a
    calibration (an identified rig, `twin.calibration.load`), the variant runs with its terms,
    physics step and mixer constants, and the controller is designed for it too.  `commander`,
    a function of the design and the rig's mixer, makes what the loop closes around instead of
    the Python controller and the mixer (e.g. the exported C, `embedded.commander.factory`).
    """
    variant = variant or sc.variant
    name = controller or sc.controller
    changes = plan_changes or {}

    def named(exc: InputError) -> InputError:
        """A plan field's error: the bare field when the caller's plan_changes set it (the caller
        names its source), else named by the scenario file."""
        field = exc.where.split(" ")[0]
        if field in ("rate_hz", "duration_s") and field in changes:
            return InputError(field, exc.expected, exc.found)
        where = f"{sc.source}: " + ("initial.attitude_deg" + exc.where[len("initial attitude"):]
                                    if field == "initial" else exc.where)
        return InputError(where, exc.expected, exc.found)

    try:
        plan = dataclasses.replace(sc.plan, **changes)
        rig = model.build(variant, path=model_path, perturbation=perturbation, parameters=calibration)
        designs.check_rate(rig, plan.rate_hz)  # refuse a bad rate before designing
        if not 1 <= plan.duration_s * plan.rate_hz <= MAX_TICKS:
            raise InputError("duration_s", f"at least one controller period (1/{plan.rate_hz:g} Hz = "
                             f"{1.0 / plan.rate_hz:g} s) and at most {MAX_TICKS:.0e} ticks "
                             f"({MAX_TICKS / plan.rate_hz / 3600:.3g} h at {plan.rate_hz:g} Hz)", plan.duration_s)
        loop.initial_data(rig, plan, rig.rotors.omega_mean_rpm)  # refuse an initial state outside the stops
    except InputError as exc:
        if exc.where.split(" ")[0] in ("rate_hz", "duration_s", "initial"):
            raise named(exc) from None
        raise
    if sc.design_variant and variant == sc.variant:
        design_rig = model.build(sc.design_variant, path=model_path, parameters=calibration)
    else:
        design_rig = rig if perturbation is None else model.build(variant, path=model_path, parameters=calibration)
    design = designs.design(name, design_rig, plan.rate_hz, preset=preset, gammas=gammas, units=units,
                             weights=weights)
    if not design.stable and warn is not None:
        print(f"warning: {name} ({preset} preset) gives an unstable sampled loop at {plan.rate_hz:g} Hz on its "
              "design model; running it anyway", file=warn)
    settings = {"scenario": sc.name, "scenario_file": sc.source, "variant": variant,
                "design_variant": design_rig.variant, "controller": name, "preset": preset, "gammas": gammas,
                "units": units, "rate_hz": plan.rate_hz,
                "duration_s": plan.duration_s, "delay_ticks": plan.delay_ticks, "seed": plan.seed,
                "physics_timestep_s": rig.timestep_s, "free": list(rig.free),
                "perturbation": None if perturbation is None else dataclasses.asdict(perturbation)}
    diverged = None
    try:
        mixer = Mixer(rig.rotors)
        closed = TorqueCommander(design.controller, mixer) if commander is None else commander(design, mixer)
        traj = loop.simulate(rig, plan, closed, should_stop=should_stop, observer=observer)
        reason, interrupted = None, False
    except loop.DivergedRun as exc:
        traj, reason, interrupted = exc.trajectory, str(exc), False
        diverged = {"t_s": exc.t_s, "quantity": exc.quantity, "reason": exc.reason}
    except loop.InterruptedRun as exc:
        traj, reason, interrupted = exc.trajectory, str(exc), True
    except InputError as exc:  # a fault that does not fit the rig or changed nothing: name the file
        if exc.where.startswith("fault "):
            raise InputError(f"{sc.source}: {exc.where}", exc.expected, exc.found) from None
        raise
    met = metrics.summary(traj, rig.free, sc.expect.settle_window_s, game_weights(design_rig),
                          disturbance_torque(rig, traj))
    fails = sc.expect.for_controller(name).check(met) if reason is None else [reason]
    status = "interrupted" if interrupted else "diverged" if reason else ("passed" if not fails else "failed")
    summary = RunSummary(settings=settings, versions=versions or {}, design=design.report, metrics=met, status=status,
                         complete=not interrupted, failures=fails, faults=[e.as_dict() for e in traj.faults],
                         diverged=diverged)
    return RunResult(rig, traj, summary, status)
