"""The identification as library calls with typed results: read logs, split them into windows,
identify the twin (one call, any method), compare a rig file with logs."""

from __future__ import annotations

import dataclasses
import fnmatch
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from quad3dof.identification import compare as compare_lib
from quad3dof.identification import fit, gamma, logs as logs_lib, manifest, rigfile, windows
from quad3dof.identification.logs import Log
from quad3dof.twin import calibration, variants
from quad3dof.core.errors import InputError

#: the shared rig's 3-DoF open-loop runs, held out by default (reference-fit.md's split)
VALIDATE_DEFAULT = "*OpenLoop/3DOF/*"
METHODS = ("twin", "gamma")
#: why closed-loop logs are not fitted (measured in an earlier prototype: 63 windows of 0.5 s from the
#: closed-loop runs, their commands recomputed by the rig chain, took the 3-DoF validation from 67 / 51
#: / 26 % to 67 / 22 / 0 % on roll / pitch / yaw)
CLOSED_LOOP_NOT_FITTED = ("closed loop: its commands near hover and the open-loop steps far from it do not fit one "
                          "thrust curve (as windows they lowered the validation); compare re-runs it instead")


def read_logs(paths: Sequence[str], manifest_path: str | None = None, kind: str | None = None,
              pattern: str | None = None) -> list[Log]:
    """Logs from CSV paths (all axes free), .mat paths described in the manifest, and/or a
    manifest selection (kind, glob pattern).

    Raises:
        InputError: no log at all (field "LOG"), a .mat path without a manifest (its path).
    """
    out: list[Log] = []
    mats = [p for p in paths if Path(p).suffix.lower() == ".mat"]
    if mats and not manifest_path:
        raise InputError(mats[0], "a .mat log with the manifest that describes it (its layout lives there)",
                         "no manifest")
    if manifest_path and (kind or pattern or not mats):  # the selection, unless only described .mat files are named
        out += manifest.read_all(manifest_path, kind=kind, pattern=pattern)
    if mats and manifest_path:
        out += [lg for lg in manifest.read_described(manifest_path, mats) if lg.source not in {o.source for o in out}]
    out += [logs_lib.read_csv(p) for p in paths if Path(p).suffix.lower() != ".mat"]
    if not out:
        raise InputError("LOG", "one or more logs or a manifest", "none")
    return out


def split(logs: Sequence[Log], validate_pattern: str | None = VALIDATE_DEFAULT
          ) -> tuple[list[windows.Window], list[windows.Window], list[tuple[str, str]]]:
    """The logs' windows (`identification.windows`): (training; validation, those whose file matches
    validate_pattern, None for none; the logs left out, with the reason each)."""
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


@dataclasses.dataclass(frozen=True)
class Identified:
    """An identification and the logs it left out.

    Attributes:
        result: the identified twin; skipped: (log, reason) of every log not fitted.
    """

    result: fit.Identification
    skipped: tuple[tuple[str, str], ...]


def identify(logs: Sequence[Log], validate_pattern: str | None = VALIDATE_DEFAULT, method: str = "twin",
             options: fit.Options = fit.DEFAULTS, progress: fit.Progress | None = None) -> Identified:
    """Identify the twin from open-loop logs by the one window rule: the windows of logs whose file
    matches validate_pattern are scored only.  method "twin" fits the MJCF's terms on MuJoCo
    (`identification.fit`); "gamma" the paper's reduced model by NLS-TRR (`identification.gamma`),
    written as a twin too.

    Raises:
        InputError: an unknown method (field "method"), no training window (field "train").
    """
    if method not in METHODS:
        raise InputError("method", f"one of {', '.join(METHODS)}", method)
    train, validate, skipped = split(logs, validate_pattern)
    if not train:
        raise InputError("train", "one or more logs with free motion to fit (open loop, rotor commands)",
                         "; ".join(f"{p}: {w}" for p, w in skipped[:3]) or "none")
    run = fit.identify if method == "twin" else gamma.identify
    return Identified(run(train, validate, options=options, progress=progress), tuple(skipped))


@dataclasses.dataclass(frozen=True)
class Comparison:
    """A rig file (the twin) against logs.

    Attributes:
        rig: the rig file compared ("" for the named variant).
        open_loop: the open-loop logs' replays (None: none given).
        closed_loop: the closed-loop re-runs' scores; closed_loop_skipped: the logs not re-run, and why.
        runs: the re-runs themselves (for a recording).
        closed_loop_bands: per re-run, the 90 % band (low, high) of the posterior's ensemble from
            motors-on (`compare.closed_loop_bands`; empty: not asked for, or the rig file has no
            posterior); closed_loop_band_coverage_90: per re-run and free axis, the fraction of the
            log's samples in it.
    """

    rig: str
    open_loop: compare_lib.OpenLoopComparison | None
    closed_loop: tuple[compare_lib.ClosedLoopScore, ...]
    closed_loop_skipped: tuple[compare_lib.Skipped, ...]
    runs: tuple[compare_lib.ClosedLoopRun, ...]
    closed_loop_bands: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    closed_loop_band_coverage_90: tuple[dict[str, float], ...] = ()


def compare(logs: Sequence[Log], rig_path: str | Path | None = None,
            commander_factory: compare_lib.CommanderFactory | None = None,
            closed_loop_bands: bool = False) -> Comparison:
    """Replay open-loop logs and re-run closed-loop ones on the twin of a rig file (None: the shipped
    identified rig, models/rig.toml); `commander_factory`: as `compare.closed_loop_runs`';
    `closed_loop_bands`: also re-run each closed-loop log with every twin of the posterior's ensemble
    (`compare.closed_loop_bands`: 32 re-runs more, with the Python rig chain).

    Raises:
        InputError: the rig file is not one (its field), a log has nothing to replay.
    """
    path = Path(rig_path) if rig_path is not None else variants.IDENTIFIED_PATH
    twin = calibration.load(path)
    closed = [lg for lg in logs if (lg.description or {}).get("kind") == "closed-loop"]
    opened = [lg for lg in logs if lg not in closed]
    posterior = rigfile.read_posterior(path)
    ol = compare_lib.open_loop(opened, twin, posterior) if opened else None
    scores, skipped, runs = compare_lib.closed_loop_runs(closed, twin, commander_factory=commander_factory) \
        if closed else ([], [], [])
    bs, cover = compare_lib.closed_loop_bands([r.log for r in runs], twin, posterior) \
        if closed_loop_bands and runs and posterior is not None else ((), ())
    return Comparison(str(path), ol, tuple(scores), tuple(skipped), tuple(runs), bs, cover)
