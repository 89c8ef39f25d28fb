"""`quad3dof run` (a scenario or a comparison) and `quad3dof replay`.

A run reaches its first tick on the simulation's own modules: Rerun (the recording is written
from the finished trajectory), the plots, the identified rig files and the tuned gains are
imported where they are used (tests/test_startup.py lists what a run may import).
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
from pathlib import Path

from quad3dof.cli.common import EXIT_FAILED, EXIT_OK, LONG_RUN_S, check_out, versions, versions_md
from quad3dof.cli.interrupt import StopRequest
from quad3dof.cli.progress import Progress
from quad3dof.scenarios import comparison, executors, loader, replay as replay_lib, runner
from quad3dof.core import outputs
from quad3dof.twin import calibration, logio
from quad3dof.core.errors import InputError


def _plan_changes(args) -> dict:
    """--rate and --duration as RunPlan fields (their ranges were checked by the parser)."""
    changes = {}
    if args.rate is not None:
        changes["rate_hz"] = args.rate
    if args.duration is not None:
        changes["duration_s"] = args.duration
    return changes


#: what a run writes in its folder: NAME plus these
RUN_OUTPUTS = (".rrd", ".csv", ".json")


def write_outputs(out: Path, name: str, rig, traj, summary: dict, record: bool, seed: int, **overlay) -> None:
    """NAME.rrd (unless not recording), then NAME.csv, then NAME.json: a summary on disk means
    the set is written.  The run owns its NAME.* in the folder: an earlier run's files are
    replaced, and an earlier recording that this run does not rewrite is removed; stderr says which."""
    earlier = [out / f"{name}{ext}" for ext in RUN_OUTPUTS if (out / f"{name}{ext}").exists()]
    stale = [p for p in earlier if p.suffix == ".rrd" and not record]
    for p in stale:
        p.unlink()
    if earlier:
        kept = [p.name for p in earlier if p not in stale]
        sys.stderr.write(f"quad3dof: {out}/ held an earlier {name} run: "
                         + "; ".join(x for x in (f"replacing {', '.join(kept)}" if kept else "",
                                                 f"removed {', '.join(p.name for p in stale)} (--no-record)"
                                                 if stale else "") if x) + "\n")
    if record:
        from quad3dof.cli import recording  # Rerun: after the last tick

        summary["recording_id"] = recording.write(out / f"{name}.rrd", rig, traj, name, seed,
                                                  settings=summary["settings"], versions=summary["versions"],
                                                  **overlay)
    outputs.write_text(out / f"{name}.csv", logio.trajectory_csv(traj))
    outputs.write_json(out / f"{name}.json", summary)


def default_out(name: str, impl: str = "python") -> Path:
    """runs/NAME/, or runs/NAME-IMPL/ for an exported chain (sil, pil, fil, hil), so that the Python run and
    the chain's run of one scenario sit side by side."""
    return Path("runs") / (name if impl == "python" else f"{name}-{impl}")


def _comparison(comp: comparison.Comparison, args) -> int:
    for flag, given in (("--controller", args.controller), ("--variant", args.variant), ("--seed", args.seed),
                        ("--gains", args.gains), ("--params", args.params), ("--connect", args.connect),
                        ("--preset", args.preset != "twin"), ("--units", args.units != "acceleration"),
                        ("--gammas", args.gammas != "model"), ("--impl", args.impl != "python")):
        if given:  # a comparison file sets these for every member (and its runs are not streamed)
            raise InputError(flag, f"no {flag} with a comparison (its file sets the controllers, variants and seeds)",
                             "given")
    check_out(args.out, folder=True)
    if args.samples is not None:
        comp = dataclasses.replace(comp, samples=args.samples)
    changes = _plan_changes(args)
    total = len(comparison.members(comp, changes, args.model_path))
    progress = Progress("runs")
    lost = None
    with executors.open_executor(args.scheduler, args.jobs) as ex:
        stop = StopRequest(f"{comp.name}: {total} runs {ex.describe()}; SIGINT (Ctrl-C) or SIGTERM starts no more "
                           "and writes the finished ones")
        with stop.installed():  # SIGINT/SIGTERM: start no more runs, finish (local) or cancel (Dask) the running
            try:                # ones, write the finished ones
                rows = comparison.run(comp, plan_changes=changes, model_path=args.model_path, progress=progress,
                                      should_stop=stop, executor=ex)
            except executors.Lost as exc:  # the finished runs are written, complete: false
                rows, lost = exc.results, exc.reason
    progress.close()
    complete = len(rows) == total
    tab = comparison.table(rows)
    out = Path(args.out) if args.out else Path("runs") / comp.name
    from quad3dof.cli import plots, recording  # after the runs

    pngs = {s: plots.box_plot_png(s, rows) for s in tab}
    for s, png in pngs.items():
        with outputs.atomic_path(out / f"{comp.name}_{s}.png") as tmp:
            tmp.write_bytes(png)
    outputs.write_text(out / f"{comp.name}.csv", comparison.to_csv(rows))
    why = f"the cluster was lost ({lost})" if lost else f"stopped by {stop.name}"
    note = "" if complete else f"**Incomplete: {why} after {len(rows)} of {total} runs.**\n\n"
    outputs.write_text(out / f"{comp.name}.md", note + comparison.markdown(comp, tab) + "\n" + versions_md())
    summary = comparison.summarize(comp, rows, total, changes, versions())
    if not args.no_record:
        recording.write_comparison(out / f"{comp.name}.rrd", comp.name, comp.seed, rows, pngs,
                                   settings=summary.settings, versions=summary.versions)
    outputs.write_json(out / f"{comp.name}.json", summary)
    print(comparison.markdown(comp, tab))
    print(f"-> {out}/")
    if lost:
        sys.stderr.write(f"quad3dof: {comp.name}: {lost}; {len(rows)} of {total} runs written (complete: false) "
                         f"-> {out}/\n")
        return EXIT_FAILED
    if stop() and complete:  # after the last run: the results are whole, the exit is theirs
        sys.stderr.write(f"quad3dof: {stop.name} came after the last run; {comp.name} is complete -> {out}/\n")
    elif stop():
        sys.stderr.write(f"quad3dof: {comp.name} stopped by {stop.name} after {len(rows)} of {total} runs; "
                         f"partial results (complete: false) -> {out}/\n")
        return stop.exit_code
    return EXIT_OK


def _impl_hook(args, made: list):
    """The runner's commander hook for --impl sil/pil/fil/hil; the tools are looked up (exit 2 naming
    a missing one) and the simavr harness built before anything is simulated."""
    from quad3dof.embedded import commander

    commander.require_tools(args.impl)
    return commander.factory(args.impl, made, (f"quad3dof run --impl {args.impl}",), args.port,
                             args.baud or commander.DEFAULT_BAUD)


def _embedded(cmd) -> dict:
    """The run's `embedded` figures; a step or a firmware that does not fit is refused with both numbers."""
    fig = cmd.figures()
    close = getattr(cmd, "close", None)
    if close is not None:
        close()
    if fig["cycles_per_step_max"] is not None and fig["step_ms_at_16mhz"] > fig["period_ms"]:
        raise InputError("--rate", f"a period the worst step fits in (worst step {fig['step_ms_at_16mhz']:.3f} ms "
                         f"= {fig['cycles_per_step_max']} cycles at 16 MHz)", f"{fig['period_ms']:g} ms")
    return fig


def run(args) -> int:
    """Run a scenario (or a comparison) and write its outputs."""
    comp = comparison.find(args.scenario)
    if comp is not None:
        return _comparison(comp, args)
    if args.jobs != 1:
        raise InputError("--jobs", "1 for a single scenario (processes are for comparisons)", args.jobs)
    for flag, given in (("--scheduler", args.scheduler), ("--samples", args.samples)):
        if given is not None:
            raise InputError(flag, "a comparison (a single scenario is one run)", given)
    check_out(args.out, folder=True)
    sc = loader.find(args.scenario)
    changes = {"record_poses": not args.no_record or args.connect is not None, **_plan_changes(args)}
    if args.seed is not None:
        changes["seed"] = args.seed
    controller, weights = args.controller, None
    if args.gains:
        from quad3dof.tuning import tune

        controller, weights = tune.load_gains(args.gains)
        if args.controller and args.controller != controller:
            raise InputError("--gains", f"a gains file for --controller {args.controller}", controller)
    if args.gammas in ("model", "paper"):
        gammas = args.gammas
    else:
        from quad3dof.identification import rigfile

        gammas = rigfile.design_model(args.gammas)
    rig_file = calibration.load(args.params) if args.params else None
    if rig_file is not None and (args.variant or sc.variant) not in ("nominal", "handbook", "roll", "pitch", "yaw",
                                                                     "roll-pitch"):
        raise InputError("--params", "an identified rig on the nominal variant or its locked-axis variants "
                         f"(not {args.variant or sc.variant}, whose own edits it would undo)", str(args.params))
    out = Path(args.out) if args.out else default_out(sc.name, args.impl)
    made: list = []  # the exported chain's commander, when --impl is not python
    if args.impl == "hil" and not args.port:
        raise InputError("--port", "the board's serial port with --impl hil (or the pty of quad3dof emulate DIR "
                         "--pty)", "none")
    for flag, given in (("--port", args.port), ("--baud", args.baud)):
        if given is not None and args.impl != "hil":
            raise InputError(flag, f"{flag} only with --impl hil", f"--impl {args.impl}")
    if args.impl == "fil":  # the sketch's set-point is fixed: refused before anything is built
        from quad3dof.embedded import fil

        try:
            fil.check_setpoint(sc.plan.setpoint)
        except InputError as exc:
            raise InputError(f"{sc.source}: [setpoint]", exc.expected, exc.found) from None
    hook = None if args.impl == "python" else _impl_hook(args, made)
    duration = changes.get("duration_s", sc.plan.duration_s)
    stop = StopRequest(f"{sc.name}: simulating {duration:g} s; SIGINT (Ctrl-C) or SIGTERM stops it and writes "
                       f"the run so far to {out}/" if duration >= LONG_RUN_S else None)
    # --connect: refused before simulating when no viewer answers; disconnected on the way out
    if args.connect:
        from quad3dof.cli import recording  # live streaming needs Rerun from the first tick
    with stop.installed(), (recording.LiveStream(args.connect) if args.connect else contextlib.nullcontext()) as live:
        # SIGINT/SIGTERM: stop at the next tick, write the partial run, exit 128 + signal
        try:
            res = runner.run_scenario(sc, variant=args.variant, controller=controller, preset=args.preset,
                                      gammas=gammas, plan_changes=changes, model_path=args.model_path,
                                      versions=versions(), units=args.units, weights=weights, should_stop=stop,
                                      observer=None if live is None else live.observe, calibration=rig_file,
                                      commander=hook)
        except BaseException:  # the exported chain's harness (simavr) stops with the run, also on failure
            for cmd in made:
                close = getattr(cmd, "close", None)
                if close is not None:
                    close()
            raise
        summary = outputs.json_ready(res.summary)  # the JSON result: settings say what was loaded by name
        if made:
            summary["embedded"] = _embedded(made[0])
        if args.gains:
            summary["settings"].update(preset="tuned", gains=str(args.gains))
        if args.gammas not in ("model", "paper"):
            summary["settings"]["gammas"] = str(args.gammas)
        if args.params:
            summary["settings"]["params"] = str(args.params)
        st = summary["settings"]
        write_outputs(out, sc.name, res.rig, res.trajectory, summary, not args.no_record, st["seed"])
        problem = None if live is None else live.finish(res.rig, res.trajectory, st, summary["versions"])
    if problem is not None:
        sys.stderr.write(f"quad3dof: the live stream to {args.connect} failed ({problem}); the run's outputs are "
                         f"written -> {out}/\n")
    if res.status == "interrupted":
        sys.stderr.write(f"quad3dof: {sc.name} stopped by {stop.name} after {len(res.trajectory.t_s)} of "
                         f"{int(round(duration * st['rate_hz']))} ticks; partial run (complete: false) -> {out}/\n")
        return stop.exit_code
    m = res.summary.metrics
    rmse = ", ".join(f"{a} {v:.3f}" for a, v in m.rmse_deg.items())
    final = ", ".join(f"{a} {v:.3f}" for a, v in m.final_error_deg.items())
    on = st["variant"] + (f" with {args.params}" if args.params else "")
    print(f"{sc.name}: {res.status} ({st['controller']} {st['preset']} on {on} at {st['rate_hz']:g} Hz, "
          f"{st['duration_s']:g} s); RMSE deg: {rmse}; final |error| deg: {final}; ITSE {m.itse:.4g}; "
          f"saturated {m.saturation_time_s:.2f} s -> {out}/")
    for f in res.summary.failures:
        print(f"  {f}")
    for fe in res.summary.faults:
        print(f"  fault {fe['name']} ({fe['kind']}, {fe['start_s']:g}-{fe['end_s']:g} s): acted at "
              f"{fe['effect_ticks']} of {fe['window_ticks']} ticks; {fe['evidence']}")
    if stop():  # the signal came after the last tick: the run is complete, and its exit is its verdict
        sys.stderr.write(f"quad3dof: {stop.name} came after the last tick; {sc.name} is complete -> {out}/\n")
    return EXIT_OK if res.status == "passed" else EXIT_FAILED


def replay(args) -> int:
    """Replay a CSV log's rotor commands on the twin and write the overlay."""
    check_out(args.out, folder=True)
    name = Path(args.log).stem
    out = Path(args.out) if args.out else Path("runs") / name
    stop = StopRequest()
    with stop.installed():  # SIGINT/SIGTERM: stop at the next tick, write the replay so far, exit 128 + signal
        res = replay_lib.replay(args.log, args.variant, args.free, args.model_path, record_poses=not args.no_record,
                                should_stop=stop)
        n = len(res.trajectory.t_s)
        summary = {"settings": {"log": str(args.log), "variant": args.variant, "free": list(res.rig.free),
                                "rate_hz": res.rate_hz, "physics_timestep_s": res.rig.timestep_s, "seed": 0},
                   "versions": versions(), "status": res.status, "complete": res.status != "interrupted",
                   "failures": [res.reason] if res.reason else [],
                   "metrics": {"rmse_twin_vs_log_deg": res.rmse_deg, "rows": n}}
        write_outputs(out, name, res.rig, res.trajectory, summary, not args.no_record, 0,
                      log_attitude_rad=res.log.attitude[:n], log_rates_rad_s=res.log.rates[:n])
    print(f"{name}: replay {res.status} on {args.variant} (free {','.join(res.rig.free)}, {res.rate_hz:g} Hz, "
          f"{n} rows); "
          f"RMSE twin vs log deg: " + ", ".join(f"{a} {v:.3f}" for a, v in res.rmse_deg.items()) + f" -> {out}/")
    print(f"  open loop: nothing holds the attitude, so a replay departs from its log as its errors grow (an "
          f"unstable rig, such as the nominal twin with its CG above the pivot, within a second or two) and an RMSE "
          f"over all {n} rows grows with the log's length; `quad3dof compare {args.log}` scores the windows "
          "identification fits")
    if stop() and res.status == "interrupted":
        return stop.exit_code
    if stop():
        sys.stderr.write(f"quad3dof: {stop.name} came after the last row; the replay is complete -> {out}/\n")
    return EXIT_OK if res.status == "completed" else EXIT_FAILED
