"""`quad3dof tune`: the paper's TCACS over a controller's weights on the twin."""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

from quad3dof.cli import recording
from quad3dof.cli.common import EXIT_FAILED, EXIT_OK, check_out, versions
from quad3dof.cli.interrupt import StopRequest
from quad3dof.cli.progress import Progress
from quad3dof.scenarios import executors
from quad3dof.tuning import tune as tune_lib
from quad3dof.core import tomlfile


def tune(args) -> int:
    """Search, confirm the winner on MuJoCo, write the gains file and its recording."""
    check_out(args.out, folder=False)
    scenarios = tuple(args.scenario or ["regulation"])
    task, note = tune_lib.plan_task(args.controller, scenarios, args.rate, args.cost, args.duration, args.simulator)
    if note:
        sys.stderr.write(f"quad3dof: tune: {note}; searching with --simulator twin\n")
    progress = Progress("iterations")
    with executors.open_executor(args.scheduler, args.jobs) as ex:
        where = ex.describe()
        stop = StopRequest(f"tune {args.controller}: searching ({args.iterations} iterations of {args.ants} ants "
                           f"{where}); SIGINT (Ctrl-C) or SIGTERM ends it after the current iteration and writes "
                           "the best point so far")
        t0 = time.perf_counter()
        with stop.installed():  # SIGINT/SIGTERM: end the search after this iteration, write the best so far
            outcome = tune_lib.tune(task, ants=args.ants, iterations=args.iterations, tol=args.tol, seed=args.seed,
                                    progress=lambda i, n, best: progress(i, n, f"best cost {best:.6g}"),
                                    should_stop=stop, executor=ex)
            elapsed = time.perf_counter() - t0
    with stop.installed():
        progress.close()
        result = outcome.result
        if outcome.lost and not math.isfinite(result.fun):
            sys.stderr.write(f"quad3dof: tune: {outcome.lost}, before any candidate with a finite cost came back; "
                             "no gains file written\n")
            return EXIT_FAILED
        if not math.isfinite(result.fun):
            sys.stderr.write(f"quad3dof: tune: all {result.nfev} candidates were refused (infeasible games, unstable "
                             "sampled loops or diverged runs); no gains file written\n")
            return EXIT_FAILED
        settings = {"seed": args.seed, "ants": args.ants, "iterations": args.iterations, "tol": args.tol}
        if stop.signum is not None or outcome.lost:
            settings["interrupted"] = stop.name if stop.signum is not None else "the cluster was lost"
        best_runs, pairs = tune_lib.finish(task, outcome, args.confirm, settings.get("interrupted"),
                                           need_runs=not args.no_record)
        doc = tune_lib.gains_document(task, result, outcome.best_cost, {**settings, "confirm": pairs})
        doc["versions"] = versions()
        out = Path(args.out) if args.out else Path("runs") / "tune" / f"{args.controller}_gains.toml"
        if not args.no_record:  # the recording first: a gains file on disk means both are written
            recording.write_tune(out.with_suffix(".rrd"), f"tune/{args.controller}", args.seed, outcome, best_runs,
                                 settings={"task": dataclasses.asdict(task), **settings}, versions=versions())
        tomlfile.write(out, doc, "quad3dof tune result: load with --gains FILE (run, gains)")
    print(f"tuned {args.controller} on {', '.join(scenarios)} ({args.cost}): best cost {result.fun:.6g} after "
          f"{result.nfev} evaluations in {elapsed:.1f} s ({result.nfev / elapsed:.1f} evaluations/s, "
          f"{where}); "
          f"{result.message} -> {out}" + ("" if args.no_record else f" and {out.with_suffix('.rrd')}"))
    if outcome.lost:
        sys.stderr.write(f"quad3dof: tune: {outcome.lost}; after {result.nit} iterations {out} holds the best point "
                         "so far (complete = false)\n")
        return EXIT_FAILED
    if stop.signum is not None:
        sys.stderr.write(f"quad3dof: tune interrupted by {stop.name} after {result.nit} iterations; {out} holds the "
                         "best point so far (complete = false)\n")
        return stop.exit_code
    return EXIT_OK
