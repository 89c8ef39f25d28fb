"""What `quad3dof identify` and `compare` do, as library functions with typed results: read
the logs, set the start point, fit or replay, and report."""

from __future__ import annotations

import dataclasses
import fnmatch
import time
from pathlib import Path

from quad3dof.identification import compare as compare_lib
from quad3dof.identification import fit, logs as logs_lib, manifest, params, twin_fit, twin_runs, windows
from quad3dof.identification import model as im
from quad3dof.identification.logs import Log
from quad3dof.twin import calibration, linear, model
from quad3dof.twin.errors import InputError


def read_logs(paths: list[str], manifest_path: str | None = None, kind: str | None = None,
              pattern: str | None = None) -> list[Log]:
    """Logs from CSV paths (all axes free), .mat paths described in the manifest, and/or a
    manifest selection (kind, glob pattern).

    Raises:
        InputError: no log at all (field "LOG"), a .mat path without a manifest entry.
    """
    out: list[Log] = []
    mats = [p for p in paths if Path(p).suffix.lower() == ".mat"]
    if mats and not manifest_path:
        raise InputError(mats[0], "a .mat log with the manifest that describes it (its layout lives there)",
                         "no manifest")
    if manifest_path and (kind or pattern or not mats):  # the selection, unless only described .mat files are named
        out += manifest.read_all(manifest_path, kind=kind, pattern=pattern)
    if mats and manifest_path:  # (mats without a manifest were refused above)
        out += [lg for lg in manifest.read_described(manifest_path, mats) if lg.source not in {o.source for o in out}]
    out += [logs_lib.read_csv(p) for p in paths if Path(p).suffix.lower() != ".mat"]
    if not out:
        raise InputError("LOG", "one or more logs or a manifest", "none")
    return out


def base_values(variant: str = "handbook") -> dict[str, float]:
    """Every value of the Gamma identification model at a variant: its Gamma, extras off, and
    its rotor constants b, d, d_cg."""
    rig = model.build(variant)
    values = im.default_values(linear.rig_gamma(rig))
    values.update({"b": rig.rotors.b, "d": rig.rotors.d, "d_cg": rig.rotors.d_cg})
    return values


@dataclasses.dataclass(frozen=True)
class IdentifyRequest:
    """What to fit.

    Attributes:
        logs: the logs (empty with twin=True).
        extras: extra term groups (identification.terms.EXTRA_GROUPS).
        params_file: start values (a parameter file), or None.
        twin: fit the twin's own Table 9 runs (start 30 % off the analytic G3, G8, G11).
        variant: with twin, the variant making the runs (default ideal); else the start model.
        horizon_s: multiple-shooting horizon [s], None for whole windows.
        fit_names: the parameters to fit (None: every one the logs inform).
        max_nfev: evaluation budget per fit stage.
    """

    logs: tuple[Log, ...] = ()
    extras: tuple[str, ...] = ()
    params_file: str | None = None
    twin: bool = False
    variant: str | None = None
    horizon_s: float | None = None
    fit_names: tuple[str, ...] | None = None
    max_nfev: int = 200

    def __post_init__(self) -> None:
        bad = [e for e in self.extras if e not in im.EXTRA_GROUPS]
        if bad:
            raise InputError("extras", f"names from {', '.join(im.EXTRA_GROUPS)}", ",".join(bad))
        if self.variant and len(model.variant_spec(self.variant).free) != 3:
            raise InputError("variant", "a variant with all axes free (the Gamma model has all three): "
                             + ", ".join(v.name for v in model.VARIANTS if len(v.free) == 3), self.variant)
        if self.twin and self.logs:
            raise InputError("twin", "no logs with the twin's own runs (it makes its own logs)", "both")
        if self.max_nfev < 1:
            raise InputError("max_nfev", "an integer >= 1", self.max_nfev)


@dataclasses.dataclass(frozen=True)
class IdentifyReport:
    """A finished identification.

    Attributes:
        result: the fit.
        logs: the logs fitted (and those left out, in result.skipped).
        extras: the extra term groups.
        elapsed_s: fitting time [s].
        truth: with twin, the analytic G3, G8, G11 of the variant (else empty).
    """

    result: fit.FitResult
    logs: tuple[Log, ...]
    extras: tuple[str, ...]
    elapsed_s: float
    truth: dict[str, float]

    def document(self) -> dict:
        """The parameter file's TOML document."""
        return fit.to_document(self.result, list(self.logs), self.extras, list(self.result.skipped))

    def summary(self) -> dict:
        """The JSON report."""
        r = self.result
        return {"logs": [lg.source for lg in self.logs], "skipped": [{"path": p, "reason": w} for p, w in r.skipped],
                "extras": list(self.extras), "elapsed_s": self.elapsed_s, "nfev": r.nfev, "cost": r.cost,
                "message": r.message, "b_fixed": {"value": r.b_fixed[0], "source": r.b_fixed[1]},
                "parameters": {p.name: dataclasses.asdict(p) for p in r.parameters},
                "per_log": [dataclasses.asdict(e) for e in r.per_log],
                **({"truth": self.truth} if self.truth else {})}


def identify(req: IdentifyRequest) -> IdentifyReport:
    """Fit the Gamma model (and extras) as the request says.

    Raises:
        InputError: a bad --fit name (field "fit") or parameter file.
        fit.FitError: the fit did not converge, or nothing can be fitted.
    """
    values = base_values(req.variant or ("ideal" if req.twin else "handbook"))
    gamma0 = im.gamma_of(values)
    if req.params_file:
        values = params.load(req.params_file, values)
    if req.twin:
        logs = twin_runs.run_table9(req.variant or "ideal")
        # start away from the truth so that the recovery means something
        start = {k: (v * 1.3 if k in ("G3", "G8", "G11") else v) for k, v in gamma0.as_dict().items()}
        gamma_start = im.gamma_of({**values, **start})
    else:
        logs = list(req.logs)
        gamma_start = im.gamma_of(values)
    if req.fit_names is not None:
        allowed = [n for n in im.UNITS if n in gamma0.as_dict() or any(n in im.EXTRA_GROUPS[g] for g in req.extras)]
        bad = [n for n in req.fit_names if n not in allowed]
        if bad or len(set(req.fit_names)) != len(req.fit_names):
            raise InputError("fit", f"distinct names from {', '.join(allowed)} (an extra's names need its group "
                             "in extras)",
                             ",".join(bad) or ",".join(req.fit_names))
    t0 = time.perf_counter()
    result = fit.identify(logs, gamma_start, extras=req.extras, constants=params.constants(values),
                          horizon_s=req.horizon_s,
                          initial={k: v for k, v in values.items() if k not in gamma0.as_dict()},
                          b_source="the model file (paper Table 1)" if not req.params_file else str(req.params_file),
                          max_nfev=req.max_nfev, names=req.fit_names)
    elapsed = time.perf_counter() - t0
    fitted = tuple(lg for lg in logs if lg.source not in {p for p, _ in result.skipped})
    truth = {n: getattr(gamma0, n) for n in ("G3", "G8", "G11")} if req.twin else {}
    return IdentifyReport(result, fitted, req.extras, elapsed, truth)


NAMED_SETS = {"paper": params.paper_set, "authors": params.authors_set}


@dataclasses.dataclass(frozen=True)
class CompareReport:
    """The twin (or the Gamma model) against logs.

    Attributes:
        params: the parameter set ("paper", "authors" or a file).
        open_loop: the open-loop replays (None: no open-loop log).
        closed_loop: the closed-loop re-runs through the rig's chain.
        closed_loop_skipped: the closed-loop logs not re-run, and why.
        closed_loop_twin: "nominal" or "calibrated" (the twin the re-runs ran on).
    """

    params: str
    open_loop: compare_lib.OpenLoopComparison | None
    closed_loop: tuple[compare_lib.ClosedLoopScore, ...] = ()
    closed_loop_skipped: tuple[compare_lib.Skipped, ...] = ()
    closed_loop_twin: str = "calibrated"


def compare(logs: list[Log], params_name: str, which: str = "gamma", horizon_s: float | None = None,
            commander_factory: compare_lib.CommanderFactory | None = None
            ) -> tuple[CompareReport, list[Log], list, list[compare_lib.ClosedLoopRun]]:
    """Open-loop replays (and closed-loop re-runs through the rig chain) of logs on a
    parameter set (a file, or "paper" / "authors"); `commander_factory`: as closed_loop_runs'.

    Returns:
        (report, replayed logs, their predictions, the closed-loop re-runs): the last three for a
        recording.
    """
    closed = [lg for lg in logs if (lg.description or {}).get("kind") == "closed-loop"]
    if params_name not in NAMED_SETS and calibration.is_rig_file(params_name):
        return _compare_identified(logs, closed, params_name, commander_factory)
    base = base_values()
    values = NAMED_SETS[params_name](base) if params_name in NAMED_SETS else params.load(params_name, base)
    opened = [lg for lg in logs if lg not in closed]
    for lg in opened:
        if lg.omega_rpm is None:
            raise InputError(lg.source, "rotor commands to replay", "a log without them")
    open_loop, replayed, preds = compare_lib.compare(opened, values, which, horizon_s) if opened else (None, [], [])
    scores: list[compare_lib.ClosedLoopScore] = []
    skipped: list[compare_lib.Skipped] = []
    runs: list[compare_lib.ClosedLoopRun] = []
    nominal = params_name in NAMED_SETS and which == "twin"
    if closed:
        scores, skipped, runs = compare_lib.closed_loop_runs(
            closed, (None if nominal else values) if which == "twin" else values, commander_factory=commander_factory)
    report = CompareReport(str(params_name), open_loop, tuple(scores), tuple(skipped),
                           "nominal" if nominal else "calibrated")
    return report, replayed, preds, runs


def _compare_identified(logs: list[Log], closed: list[Log], path: str,
                        commander_factory: compare_lib.CommanderFactory | None = None
                        ) -> tuple[CompareReport, list[Log], list, list[compare_lib.ClosedLoopRun]]:
    """The identified twin (a `[rig]` file) against logs: the open-loop logs' windows replayed by
    MuJoCo from their measured state, the closed-loop logs re-run through the rig's chain."""
    cal = calibration.load(path)
    opened = [lg for lg in logs if lg not in closed]
    wins: list[windows.Window] = []
    left: list[compare_lib.Skipped] = []
    for lg in opened:
        w = windows.select(lg) if lg.omega_rpm is not None else None
        if w is None:
            left.append(compare_lib.Skipped(lg.source, "no rotor commands" if lg.omega_rpm is None else
                                            "no free motion (it never leaves its stop)"))
        else:
            wins.append(w)
    preds = twin_fit.simulate(wins, [cal.parameters], cal.timestep_s)[0] if wins else []
    open_loop = compare_lib.OpenLoopComparison("twin", twin_fit.score(wins, preds), tuple(left)) \
        if opened else None
    scores, skipped, runs = compare_lib.closed_loop_runs(closed, cal, commander_factory=commander_factory) \
        if closed else ([], [], [])
    return (CompareReport(path, open_loop, tuple(scores), tuple(skipped), "identified"),
            [dataclasses.replace(w.log, window=(w.start, w.stop)) for w in wins], preds, runs)


#: why closed-loop logs are not fitted by the twin identification (measured: 63 windows of 0.5 s
#: from the closed-loop runs, their commands recomputed by the rig chain, took the 3-DoF
#: validation from 67 / 51 / 26 % to 67 / 22 / 0 % on roll / pitch / yaw)
CLOSED_LOOP_NOT_FITTED = ("closed loop: its commands near hover and the open-loop steps far from it do not fit one "
                          "thrust curve (as windows they lowered the validation); re-run with compare instead")


def identify_twin(logs: list[Log], validate_pattern: str | None = "*OpenLoop/3DOF/*", starts: int = 3,
                  timestep_s: float = twin_fit.FIT_TIMESTEP_S, seed: int = 0, bootstrap: int = 0, jobs: int = 1,
                  hold: bool = True, bootstrap_nfev: int = twin_fit.BOOTSTRAP_NFEV, executor=None
                  ) -> tuple[twin_fit.TwinFit, list[tuple[str, str]]]:
    """Identify the MuJoCo twin from open-loop logs: their windows (`identification.windows`),
    those whose file matches validate_pattern held out and scored only (None: fit them all).
    The terms the data cannot pin are held at their priors (hold); with bootstrap > 0, that many
    run-level resamples of the training windows (seeded by seed, in jobs processes) give each
    free term's 5-95 % interval.  `executor` (`scenarios.executors`; default: jobs processes) runs the
    starts' screening and the resamples.

    Raises:
        InputError: bootstrap < 0 (field "bootstrap"), jobs < 1 (field "jobs"), no training window.

    Returns:
        (the fit, the logs left out with the reason each).
    """
    if bootstrap < 0:
        raise InputError("bootstrap", "an integer >= 0 (0: no bootstrap)", bootstrap)
    if jobs < 1:
        raise InputError("jobs", "an integer >= 1", jobs)
    train, validate, skipped = twin_windows(logs, validate_pattern)
    result = twin_fit.fit(train, validate, starts=starts, timestep_s=timestep_s, seed=seed, hold=hold, jobs=jobs,
                          executor=executor)
    if bootstrap:
        result = dataclasses.replace(result, bootstrap=twin_fit.bootstrap(result, bootstrap, seed, jobs,
                                                                           max_nfev=bootstrap_nfev, executor=executor))
    return result, skipped


def twin_windows(logs: list[Log], validate_pattern: str | None = "*OpenLoop/3DOF/*"
                 ) -> tuple[list[windows.Window], list[windows.Window], list[tuple[str, str]]]:
    """The twin identification's windows of open-loop logs (`identification.windows`): (training,
    validation: those whose file matches validate_pattern, None for none; the logs left out with
    the reason each)."""
    train: list[windows.Window] = []
    validate: list[windows.Window] = []
    skipped: list[tuple[str, str]] = []
    for lg in logs:
        if (lg.description or {}).get("kind") == "closed-loop":
            skipped.append((lg.source, CLOSED_LOOP_NOT_FITTED))
            continue
        if lg.omega_rpm is None:
            skipped.append((lg.source, "no rotor commands"))
            continue
        w = windows.select(lg)
        if w is None:
            skipped.append((lg.source, "no free motion (it never leaves its stop, or moves less than "
                                       f"{windows.EXCURSION_DEG:g} deg)"))
            continue
        if w.family == "other":
            skipped.append((lg.source, "not a motor-driven open-loop step (hand-driven swings, another stop)"))
            continue
        held_out = validate_pattern is not None and fnmatch.fnmatch(lg.source.split(": ")[-1], validate_pattern)
        (validate if held_out else train).append(w)
    return train, validate, skipped
