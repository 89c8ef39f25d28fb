"""`quad3dof` command line: run, replay, list, model.

Exit status: 0 success (run: pass criteria hold), 1 run failed its criteria or
diverged, 2 bad input (one line on stderr naming the field and what was expected).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
from pathlib import Path

import numpy as np

from quad3dof import __version__
from quad3dof.twin.errors import InputError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
#: runs at least this long [s, simulated] say on stderr that they started and how to stop them
LONG_RUN_S = 60.0
#: the shared real-rig manifest next to a checkout (shared/ beside the repository)
REPO_SHARED_MANIFEST = Path(__file__).resolve().parent.parent / "shared" / "rig-data" / "manifest.toml"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> None:  # noqa: D102
        sys.stderr.write(f"quad3dof: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def _versions() -> dict:
    """The software that makes a result, from the installed distributions' metadata (importing
    rerun only to read its version cost 0.7-1.8 s of every command)."""
    from importlib import metadata

    dists = {"mujoco": "mujoco", "numpy": "numpy", "scipy": "scipy", "python-control": "control",
             "rerun-sdk": "rerun-sdk"}
    out = {"quad3dof": __version__, "python": platform.python_version()}
    for key, dist in dists.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = "not installed"
    return out


def _versions_toml() -> str:
    """A [versions] table for TOML results (readers ignore it)."""
    return "\n[versions]  # the software that wrote this file\n" + "".join(
        f'{k} = "{v}"\n' for k, v in sorted(_versions().items()))


def _versions_md() -> str:
    """A last line for Markdown results: the software that wrote them."""
    return "\n_Made with " + ", ".join(f"{k} {v}" for k, v in sorted(_versions().items())) + "._\n"


def _finite_float(name: str):
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number, found {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name}: expected a finite number, found {text!r}")
        return v
    return conv


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed: expected a non-negative integer, found {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"--seed: expected a non-negative integer, found {text!r}")
    return v


def _int_at_least(name: str, low: int):
    """An integer option (the range is checked by the command, as InputError)."""
    def conv(text: str) -> int:
        try:
            return int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected an integer >= {low}, found {text!r}") from None
    return conv


def _check_out(path, folder: bool, option: str = "--out") -> None:
    """Refuse an output path that cannot be written before any work is done (bad input, not a crash)."""
    if path is None:
        return
    p = Path(path)
    if folder and p.exists() and not p.is_dir():
        raise InputError(option, "a folder for the outputs (or a new path)", f"{p} is a file")
    if not folder and p.is_dir():
        raise InputError(option, "a file path for the output", f"{p} is a folder")
    for parent in (p if folder else p.parent, *(p if folder else p.parent).parents):
        if parent.exists():
            if not parent.is_dir():
                raise InputError(option, "a path whose parent folders are folders", f"{parent} is a file")
            break


MAX_HORIZON_S = 3600.0  # a longer --horizon is the whole-window replay: leave the option out


def _horizon(value) -> None:
    if value is not None and not 0 < value <= MAX_HORIZON_S:
        raise InputError("--horizon", f"a prediction horizon in (0, {MAX_HORIZON_S:g}] s (leave it out for "
                         "whole-window replays)", value)


def _rate_divides(rig, rate: float, option: str = "--rate") -> None:
    """The controller rate must divide the physics rate (one tick = whole physics steps)."""
    from quad3dof.twin import loop

    from quad3dof.control.names import MIN_RATE_HZ

    try:
        loop.steps_per_tick(rig.timestep_s, rate)
    except InputError as exc:
        raise InputError(option, exc.expected, exc.found) from None
    if rate < MIN_RATE_HZ:
        raise InputError(option, f"a controller rate >= {MIN_RATE_HZ:g} Hz (the sampled designs overflow below)",
                         rate)


def _write_outputs(out: Path, name: str, rig, traj, summary: dict, record: bool, seed: int, **overlay) -> None:
    from quad3dof.twin import logio, outputs

    if record:  # .rrd, then CSV, then the JSON summary: a summary on disk means the set is written
        from quad3dof import recording

        summary["recording_id"] = recording.write(out / f"{name}.rrd", rig, traj, name, seed,
                                                  settings=summary["settings"], versions=summary["versions"],
                                                  **overlay)
    outputs.write_text(out / f"{name}.csv", logio.trajectory_csv(traj))
    outputs.write_json(out / f"{name}.json", summary)


def _progress(done: int, total: int) -> None:
    if sys.stderr.isatty():
        width = 30
        fill = int(width * done / total)
        sys.stderr.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _tune_progress(iteration: int, iterations: int, best_cost: float) -> None:
    if sys.stderr.isatty():
        width = 30
        fill = int(width * iteration / iterations)
        sys.stderr.write(f"\r[{'#' * fill}{'.' * (width - fill)}] iteration {iteration}/{iterations}  "
                         f"best cost {best_cost:.6g}   ")
        sys.stderr.flush()


def _plan_changes(args) -> dict:
    """--rate and --duration as RunPlan fields, refused when not positive."""
    changes = {}
    if args.rate is not None:
        if args.rate <= 0:
            raise InputError("--rate", "a positive controller rate [Hz]", args.rate)
        changes["rate_hz"] = args.rate
    if args.duration is not None:
        if args.duration <= 0:
            raise InputError("--duration", "a positive duration [s]", args.duration)
        changes["duration_s"] = args.duration
    return changes


def cmd_comparison(comp, args) -> int:
    import csv
    import io

    from quad3dof import plots
    from quad3dof.scenarios import comparison
    from quad3dof.twin import outputs

    if args.jobs < 1:
        raise InputError("--jobs", "an integer >= 1", args.jobs)
    _check_out(args.out, folder=True)
    changes = _plan_changes(args)
    from quad3dof.interrupt import StopRequest

    total = len(comparison.members(comp, changes, args.model))
    stop = StopRequest(f"{comp.name}: {total} runs in {args.jobs} process{'es' if args.jobs > 1 else ''}; SIGINT "
                       "(Ctrl-C) or SIGTERM starts no more and writes the finished ones")
    with stop.installed():  # SIGINT/SIGTERM: start no more runs, finish the running ones, write those
        rows = comparison.run(comp, jobs=args.jobs, plan_changes=changes, model_path=args.model, progress=_progress,
                              should_stop=stop)
    complete = len(rows) == total
    tab = comparison.table(rows)
    out = Path(args.out) if args.out else Path("runs") / comp.name
    pngs = {s: plots.box_plot_png(s, rows) for s in tab}
    for s, png in pngs.items():
        with outputs.atomic_path(out / f"{comp.name}_{s}.png") as tmp:
            tmp.write_bytes(png)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["scenario", "controller", "sample", "seed", "status", "rmse_roll_deg", "rmse_pitch_deg",
                "rmse_yaw_deg", "rmse_roll_pitch_deg", "itse", "game_cost", "saturation_time_s"])
    for r in rows:
        w.writerow([r["scenario"], r["controller"], r["sample"], r["seed"], r["status"]]
                   + [f"{r['rmse_deg'][a]:.9g}" if a in r["rmse_deg"] else "" for a in ("roll", "pitch", "yaw")]
                   + [f"{r['rmse_roll_pitch_deg']:.9g}", f"{r['itse']:.9g}", f"{r['game_cost']:.9g}",
                      f"{r['saturation_time_s']:.9g}"])
    outputs.write_text(out / f"{comp.name}.csv", buf.getvalue())
    note = "" if complete else f"**Incomplete: stopped by {stop.name} after {len(rows)} of {total} runs.**\n\n"
    outputs.write_text(out / f"{comp.name}.md", note + comparison.markdown(comp, tab) + "\n" + _versions_md())
    summary = {"settings": {"comparison": comp.name, "file": comp.source, "controllers": list(comp.controllers),
                            "scenarios": list(comp.scenarios), "samples": comp.samples, "seed": comp.seed,
                            "plan_changes": changes},
               "versions": _versions(), "table": tab, "runs": rows, "complete": complete,
               "runs_done": len(rows), "runs_total": total}
    if not args.no_record:
        from quad3dof import recording

        recording.write_comparison(out / f"{comp.name}.rrd", comp.name, comp.seed, rows, pngs,
                                   settings=summary["settings"], versions=summary["versions"])
    outputs.write_json(out / f"{comp.name}.json", summary)
    print(comparison.markdown(comp, tab))
    print(f"-> {out}/")
    if stop():
        sys.stderr.write(f"quad3dof: {comp.name} stopped by {stop.name} after {len(rows)} of {total} runs; "
                         f"partial results (complete: {str(complete).lower()}) -> {out}/\n")
        return stop.exit_code
    return EXIT_OK


def cmd_run(args) -> int:
    from quad3dof.scenarios import comparison, loader, runner

    comp = comparison.find(args.scenario)
    if comp is not None:
        return cmd_comparison(comp, args)
    if args.jobs != 1:
        raise InputError("--jobs", "1 for a single scenario (processes are for comparisons)", args.jobs)
    _check_out(args.out, folder=True)
    sc = loader.find(args.scenario)
    changes = {"record_poses": not args.no_record, **_plan_changes(args)}
    if args.seed is not None:
        changes["seed"] = args.seed
    controller, weights = args.controller, None
    if args.gains:
        from quad3dof.identification import tune

        controller, weights = tune.load_gains(args.gains)
        if args.controller and args.controller != controller:
            raise InputError("--gains", f"a gains file for --controller {args.controller}", controller)
    from quad3dof.interrupt import StopRequest

    out = Path(args.out) if args.out else Path("runs") / sc.name
    duration = changes.get("duration_s", sc.plan.duration_s)
    stop = StopRequest(f"{sc.name}: simulating {duration:g} s; SIGINT (Ctrl-C) or SIGTERM stops it and writes "
                       f"the run so far to {out}/" if duration >= LONG_RUN_S else None)
    with stop.installed():  # SIGINT/SIGTERM: stop at the next tick, write the partial run, exit 128 + signal
        res = runner.run_scenario(sc, variant=args.variant, controller=controller, preset=args.preset,
                                  gammas=args.gammas, plan_changes=changes, model_path=args.model,
                                  versions=_versions(), units=args.units, weights=weights, should_stop=stop)
        if args.gains:
            res.summary["settings"].update(preset="tuned", gains=str(args.gains))
        st = res.summary["settings"]
        _write_outputs(out, sc.name, res.rig, res.trajectory, res.summary, not args.no_record, st["seed"])
    if res.status == "interrupted":
        sys.stderr.write(f"quad3dof: {sc.name} stopped by {stop.name} after {len(res.trajectory.t_s)} of "
                         f"{int(round(duration * st['rate_hz']))} ticks; partial run (complete: false) -> {out}/\n")
        return stop.exit_code
    m = res.summary["metrics"]
    rmse = ", ".join(f"{a} {v:.3f}" for a, v in m["rmse_deg"].items())
    final = ", ".join(f"{a} {v:.3f}" for a, v in m["final_error_deg"].items())
    print(f"{sc.name}: {res.status} ({st['controller']} {st['preset']} on {st['variant']} at {st['rate_hz']:g} Hz, "
          f"{st['duration_s']:g} s); RMSE deg: {rmse}; final |error| deg: {final}; ITSE {m['itse']:.4g}; "
          f"saturated {m['saturation_time_s']:.2f} s -> {out}/")
    for f in res.summary["failures"]:
        print(f"  {f}")
    for f in res.summary.get("faults", []):
        print(f"  fault {f['name']} ({f['kind']}, {f['start_s']:g}-{f['end_s']:g} s): acted at {f['effect_ticks']} of "
              f"{f['window_ticks']} ticks; {f['evidence']}")
    if stop():  # the signal came after the last tick: the outputs are complete, the exit says it came
        return stop.exit_code
    return EXIT_OK if res.status == "passed" else EXIT_FAILED


def cmd_replay(args) -> int:
    from quad3dof.twin import logio, loop, model
    from quad3dof.twin.ahrs import AhrsConfig
    from quad3dof.twin.units import DEG_PER_RAD

    _check_out(args.out, folder=True)
    log = logio.read_csv(args.log)
    variant = args.variant or "nominal"
    free = model.parse_axes(args.free, "--free") if args.free else None
    try:
        rig = model.build(variant, free=free, path=args.model)
    except InputError as exc:  # the free axes came from --free
        raise (InputError("--free", exc.expected, exc.found) if exc.where == "free" else exc) from None
    dt = np.diff(log.t_s)
    if len(log.t_s) < 2 or np.max(np.abs(dt - dt.mean())) > 1e-6 * max(1.0, dt.mean()) + 1e-9:
        raise InputError(f"{args.log}: column t_s", "evenly spaced rows (one row per controller tick)",
                         f"spacing {dt.min():.6g} to {dt.max():.6g} s" if len(dt) else "one row")
    rate = 1.0 / float(dt.mean())
    rate = round(rate, 6)
    _rate_divides(rig, rate, f"{args.log}: column t_s (row spacing {float(dt.mean()):.6g} s)")
    x0 = np.where([a in rig.free for a in model.AXES], log.attitude[0], 0.0)
    w0 = np.where([a in rig.free for a in model.AXES], log.rates[0], 0.0)
    plan = loop.RunPlan(duration_s=len(log.t_s) / rate, rate_hz=rate, attitude0_deg=tuple(np.degrees(x0)),
                        rates0_dps=tuple(np.degrees(w0)), omega0_rpm=tuple(log.omega_rpm[0]),
                        ahrs=AhrsConfig.noiseless(), record_poses=not args.no_record)
    try:  # the log's first row must be a state the twin can start from
        loop.initial_data(rig, plan, rig.rotors.omega_mean_rpm)
    except InputError as exc:
        raise InputError(f"{args.log}: row 2 ({exc.where})", exc.expected, exc.found) from None
    name = Path(args.log).stem
    out = Path(args.out) if args.out else Path("runs") / name
    from quad3dof.interrupt import StopRequest

    stop = StopRequest()
    with stop.installed():  # SIGINT/SIGTERM: stop at the next tick, write the replay so far, exit 128 + signal
        try:
            traj = loop.simulate(rig, plan, loop.Playback(log.omega_rpm), should_stop=stop)
            status = "completed"
            reason = None
        except loop.DivergedRun as exc:
            traj, status, reason = exc.trajectory, "diverged", str(exc)
        except loop.InterruptedRun as exc:
            traj, status, reason = exc.trajectory, "interrupted", str(exc)
    n = len(traj.t_s)
    err = {}
    for i, axis in enumerate(model.AXES):
        if axis in rig.free and n:
            e = traj.state[:n, i] - log.attitude[:n, i]
            if axis == "yaw":
                e = (e + np.pi) % (2 * np.pi) - np.pi
            err[axis] = float(np.sqrt(np.mean(e**2)) * DEG_PER_RAD)
    summary = {"settings": {"log": str(args.log), "variant": variant, "free": list(rig.free), "rate_hz": rate,
                            "physics_timestep_s": rig.timestep_s, "seed": 0},
               "versions": _versions(), "status": status, "complete": status != "interrupted",
               "failures": [reason] if reason else [],
               "metrics": {"rmse_twin_vs_log_deg": err, "rows": n}}
    _write_outputs(out, name, rig, traj, summary, not args.no_record, 0,
                   log_attitude_rad=log.attitude[:n], log_rates_rad_s=log.rates[:n])
    print(f"{name}: replay {status} on {variant} (free {','.join(rig.free)}, {rate:g} Hz, {n} rows); "
          f"RMSE twin vs log deg: " + ", ".join(f"{a} {v:.3f}" for a, v in err.items()) + f" -> {out}/")
    if stop():
        return stop.exit_code
    return EXIT_OK if status == "completed" else EXIT_FAILED


def cmd_gains(args) -> int:
    from quad3dof.control import registry
    from quad3dof.twin import model

    rig = model.build(args.variant, path=args.model)
    _rate_divides(rig, args.rate)
    weights = None
    if args.gains:
        from quad3dof.identification import tune

        controller, weights = tune.load_gains(args.gains)
        if controller != args.controller:
            raise InputError("--gains", f"a gains file for --controller {args.controller}", controller)
    d = registry.design(args.controller, rig, args.rate, preset=args.preset, gammas=args.gammas, r_d=args.rd,
                        units=args.units, weights=weights)
    if args.json:
        print(json.dumps(d.report, indent=2, sort_keys=True))
        return EXIT_OK
    rep = d.report
    print(f"{args.controller} ({args.preset} preset, {rep['gammas']} Gamma, {args.units} weights) at {args.rate:g} Hz: "
          f"sampled loop {'stable' if d.stable else 'UNSTABLE'}")
    for axis in ("roll", "pitch", "yaw"):
        e = rep.get(axis)
        if not isinstance(e, dict):
            continue
        line = [f"  {axis:5s}"]
        for key in ("K", "K_d", "K_sampled"):
            if e.get(key) is not None:
                line.append(f"{key} [" + ", ".join(f"{v:.6g}" for v in e[key]) + "]")
        if "poles" in e:
            line.append("poles " + ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in e["poles"]))
        for key in ("spectral_radius", "spectral_radius_running", "phase_margin_deg", "gain_margin", "saddle_margin"):
            if e.get(key) is not None:
                line.append(f"{key} {e[key]:.4g}")
        print("; ".join(line))
    if "gains" in rep:
        print("  gains: " + json.dumps(rep["gains"]) + f"; spectral radius {rep['spectral_radius_running']}")
    return EXIT_OK


def _read_logs(args, default_free=None):
    """Logs from plain paths (CSV: all axes free) and/or a manifest selection."""
    from quad3dof.identification import logs as logs_mod
    from quad3dof.identification import manifest

    out = []
    if args.manifest:
        out += manifest.read_all(args.manifest, kind=args.kind, pattern=args.match)
    for path in args.logs:
        p = Path(path)
        if p.suffix.lower() == ".mat":
            raise InputError(str(p), "a .mat log named through --manifest (its layout lives there)", "a bare .mat path")
        out.append(logs_mod.read_csv(p) if default_free is None else logs_mod.read_csv(p, default_free))
    if not out:
        raise InputError("LOG", "one or more CSV logs or a --manifest", "none")
    return out


def _extras(text: str | None) -> tuple[str, ...]:
    from quad3dof.identification.model import EXTRA_GROUPS

    if not text:
        return ()
    items = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in items if s not in EXTRA_GROUPS]
    if bad:
        raise InputError("--extras", f"names from {', '.join(EXTRA_GROUPS)}", ",".join(bad))
    return items


def cmd_identify(args) -> int:
    import time

    from quad3dof.identification import fit, params, twin_runs
    from quad3dof.identification import model as im
    from quad3dof.twin import linear, model, outputs

    extras = _extras(args.extras)
    _check_out(args.out, folder=False)
    _horizon(args.horizon)
    if args.variant and len(model.variant_spec(args.variant).free) != 3:
        raise InputError("--variant", "a variant with all axes free (the Gamma model has all three): "
                         + ", ".join(v.name for v in model.VARIANTS if len(v.free) == 3), args.variant)
    base_rig = model.build(args.variant or ("ideal" if args.twin else "nominal"))
    gamma0 = linear.rig_gamma(base_rig)
    values = im.default_values(gamma0)
    values.update({"b": base_rig.rotors.b, "d": base_rig.rotors.d, "d_cg": base_rig.rotors.d_cg})
    if args.params:
        values = params.load(args.params, values)
    if args.twin:
        if args.logs or args.manifest:
            raise InputError("--twin", "no LOG or --manifest with --twin (it makes its own logs)", "both")
        logs = twin_runs.run_table9(args.variant or "ideal")
        # start away from the truth so that the recovery means something
        start = {k: (v * 1.3 if k in ("G3", "G8", "G11") else v) for k, v in gamma0.as_dict().items()}
        gamma_start = model_gamma = im.gamma_of({**values, **start})
        del model_gamma
    else:
        logs = _read_logs(args)
        gamma_start = im.gamma_of(values)
    t0 = time.perf_counter()
    if args.max_nfev < 1:
        raise InputError("--max-nfev", "an integer >= 1", args.max_nfev)
    names = None
    if args.fit:
        allowed = [n for n in im.UNITS if n in gamma0.as_dict() or any(n in im.EXTRA_GROUPS[g] for g in extras)]
        names = tuple(n.strip() for n in args.fit.split(","))
        bad = [n for n in names if n not in allowed]
        if bad or len(set(names)) != len(names):
            raise InputError("--fit", f"distinct names from {', '.join(allowed)} (extras need --extras)",
                             ",".join(bad) or args.fit)
    try:  # --horizon was checked by _horizon above
        result = fit.identify(logs, gamma_start, extras=extras, constants=params.constants(values), horizon_s=args.horizon,
                              initial={k: v for k, v in values.items() if k not in gamma0.as_dict()},
                              b_source="the model file (paper Table 1)" if not args.params else str(args.params),
                              max_nfev=args.max_nfev, names=names)
    except fit.FitError as exc:
        sys.stderr.write(f"quad3dof: identification failed: {exc}\n")
        return EXIT_FAILED
    elapsed = time.perf_counter() - t0
    report = {"logs": [lg.source for lg in logs], "extras": list(extras), "elapsed_s": elapsed,
              "nfev": result.nfev, "cost": result.cost, "message": result.message,
              "b_fixed": {"value": result.b_fixed[0], "source": result.b_fixed[1]},
              "parameters": {p.name: {"value": p.value, "ci95": p.ci95, "unit": p.unit, "at_bound": p.at_bound,
                                      "identifiable": p.identifiable, "initial": p.initial} for p in result.parameters},
              "per_log": result.per_log}
    if args.twin:
        report["truth"] = {n: getattr(gamma0, n) for n in ("G3", "G8", "G11")}
    if args.out:
        outputs.write_text(args.out, fit.to_toml(result, logs, extras) + _versions_toml())
    if args.json:
        from quad3dof.control.registry import json_ready
        print(json.dumps(json_ready(report), indent=2, sort_keys=True))
        return EXIT_OK
    print(f"identified {len(result.parameters)} parameters from {len(logs)} logs in {elapsed:.2f} s "
          f"({result.nfev} evaluations; b = {result.b_fixed[0]:.6g} held fixed, from {result.b_fixed[1]})")
    for p in result.parameters:
        flag = "" if p.identifiable else ("  (at a bound)" if p.at_bound else "  (not identifiable from these logs)")
        truth = f"  [model {getattr(gamma0, p.name):.6g}]" if args.twin and p.name in ("G3", "G8", "G11") else ""
        print(f"  {p.name:10s} {p.value:12.6g} +- {p.ci95:9.3g} {p.unit}{truth}{flag}")
    for e in result.per_log:
        fitp = ", ".join(f"{a} {v:.1f} %" for a, v in e["fit_percent"].items())
        print(f"  {e['path']}: fit {fitp}")
    if args.out:
        print(f"-> {args.out}")
    return EXIT_OK


def cmd_compare(args) -> int:
    from quad3dof.identification import compare, params
    from quad3dof.identification import model as im
    from quad3dof.twin import linear, model, outputs

    _horizon(args.horizon)
    _check_out(args.out, folder=True)
    rig = model.build("nominal")
    base = im.default_values(linear.rig_gamma(rig))
    base.update({"b": rig.rotors.b, "d": rig.rotors.d, "d_cg": rig.rotors.d_cg})
    named = {"paper": params.paper_set, "authors": params.authors_set}
    values = named[args.params](base) if args.params in named else params.load(args.params, base)
    logs = _read_logs(args)
    closed = [lg for lg in logs if (lg.description or {}).get("kind") == "closed-loop"]
    logs = [lg for lg in logs if lg not in closed]
    for lg in logs:
        if lg.omega_rpm is None:
            raise InputError(lg.source, "rotor commands to replay", "a log without them")
    result, replayed, preds = (compare.compare(logs, values, args.model, args.horizon) if logs
                               else ({"model": args.model, "logs": []}, [], []))
    cl_values = None
    if closed:
        cl_values = None if args.params in ("paper", "authors") and args.model == "twin" else values
        result["closed_loop"], result["closed_loop_skipped"] = compare.closed_loop(
            closed, cl_values if args.model == "twin" else values)
    result["params"] = str(args.params)
    result["versions"] = _versions()
    if args.out:
        out = Path(args.out)
        if not args.no_record:  # the recording first: the JSON on disk means both are written
            from quad3dof import recording

            result["recording_id"] = recording.write_compare(
                out / "compare.rrd", "compare", replayed, preds, args.model,
                settings={"params": str(args.params), "model": args.model, "logs": [lg.source for lg in replayed],
                          "horizon_s": args.horizon}, versions=result["versions"])
        outputs.write_json(out / "compare.json", _json(result))
    if args.json:
        print(json.dumps(_json(result), indent=2, sort_keys=True))
        return EXIT_OK
    for e in result.get("closed_loop", []):
        row = ", ".join(f"{a} {e['fit_percent'][a]:.1f} % / {e['rmse_deg'][a]:.2f} deg" for a in e["fit_percent"])
        twin_kind = "nominal" if cl_values is None else "calibrated"
        print(f"  closed loop on the {twin_kind} twin: {e['path']} ({e['status']}): {row}")
    for e in result.get("closed_loop_skipped", []):
        print(f"  not re-run: {e['path']}: {e['reason']}")
    if not result["logs"]:
        return EXIT_OK
    print(f"open-loop replay on the {args.model} model with {args.params}:")
    for key, title in (("logs", "open loop"), ("horizon_logs", f"{args.horizon:g} s ahead" if args.horizon else None)):
        if key not in result:
            continue
        print(f"  {title}:")
        for e in result[key]:
            row = ", ".join(f"{a} {e['fit_percent'][a]:.1f} % / {e['rmse_deg'][a]:.2f} deg" for a in e["fit_percent"])
            print(f"    {e['path']}: {row}")
    return EXIT_OK


def _json(obj):
    from quad3dof.control.registry import json_ready

    return json_ready(obj)


def _default_manifest(log: str | None) -> Path:
    """Without --describe: the nearest manifest.toml above the log, else the shared one beside
    the checkout or the working folder (../shared/rig-data/manifest.toml)."""
    candidates = [d / "manifest.toml" for d in Path(log).resolve().parents] if log else []
    candidates += [REPO_SHARED_MANIFEST, Path.cwd().parent / "shared" / "rig-data" / "manifest.toml"]
    for c in candidates:
        if c.is_file():
            return c
    raise InputError("--describe", "a manifest TOML (none above the log, none at ../shared/rig-data/manifest.toml)",
                     "missing")


def cmd_convert(args) -> int:
    from quad3dof.identification import manifest
    from quad3dof.twin import outputs

    if not args.all and (not args.log or not args.out):
        raise InputError("convert", "LOG.mat --describe MANIFEST.toml --out LOG.csv (or --all)", "missing arguments")
    describe = Path(args.describe) if args.describe else _default_manifest(args.log)
    entries = manifest.load(describe)
    if args.all:
        out_dir = Path(args.out or "runs/converted")
        _check_out(out_dir, folder=True)
        done, skipped, texts = 0, [], []
        for e in entries:  # read (and validate) every log before writing any
            log = manifest.read_entry(e, describe.parent, f"{describe}: {e['file']}")
            if log.omega_rpm is None:
                skipped.append(e["file"])
                continue
            texts.append((out_dir / (Path(e["file"]).with_suffix(".csv")), log.to_csv_text()))
        for path, text in texts:
            outputs.write_text(path, text)
            done += 1
        print(f"converted {done} logs -> {out_dir}/; skipped {len(skipped)} without rotor commands")
        return EXIT_OK
    _check_out(args.out, folder=False)
    target = Path(args.log).resolve()
    match = [e for e in entries if (describe.parent / e["file"]).resolve() == target]
    if not match:
        raise InputError(f"{describe}", f"a [[log]] entry whose file is {args.log}", "none")
    log = manifest.read_entry(match[0], describe.parent, f"{describe}: {match[0]['file']}")
    if log.omega_rpm is None:
        raise InputError(f"{args.log}", "rotor commands (the CSV schema needs omega1..4)", "a log without them")
    outputs.write_text(args.out, log.to_csv_text())
    print(f"{args.log} -> {args.out} ({len(log.t_s)} rows, free {','.join(log.free)})")
    return EXIT_OK


def cmd_tune(args) -> int:
    import dataclasses
    import time

    from quad3dof.identification import tune
    from quad3dof.scenarios import loader, runner
    from quad3dof.twin import outputs

    scenarios = tuple(args.scenario or ["regulation"])
    for s in scenarios:
        loader.find(s)
    if args.cost not in tune.COSTS:
        raise InputError("--cost", f"one of {', '.join(tune.COSTS)}", args.cost)
    for name, v, low in (("--ants", args.ants, 2), ("--iterations", args.iterations, 1), ("--jobs", args.jobs, 1)):
        if v < low:
            raise InputError(name, f"an integer >= {low}", v)
    if not args.tol > 0:
        raise InputError("--tol", "a tolerance > 0", args.tol)
    if args.confirm < 0:
        raise InputError("--confirm", "an integer >= 0", args.confirm)
    _check_out(args.out, folder=False)
    from quad3dof.twin import model

    _rate_divides(model.build("nominal"), args.rate)
    if args.duration is not None and not 1.0 / args.rate <= args.duration <= 3600.0:
        raise InputError("--duration", f"a duration of one controller period (1/{args.rate:g} Hz) to 3600 s "
                         "per candidate run", args.duration)
    tune.space(args.controller)
    model_kind = args.model or ("fast" if args.controller in tune.FAST_CONTROLLERS and args.cost == "itse" else "twin")
    if model_kind == "fast" and (args.controller not in tune.FAST_CONTROLLERS or args.cost != "itse"):
        raise InputError("--model", f"twin for {args.controller} with --cost {args.cost} "
                         f"(the fast model covers {', '.join(tune.FAST_CONTROLLERS)} with itse)", "fast")
    task = tune.Task(args.controller, scenarios, args.rate, args.cost, args.duration, model_kind)
    if model_kind == "fast":  # the plants are built here, so that what the fast model lacks is refused up front
        try:
            tune.fast_plants(task)
        except InputError:
            if args.model == "fast":
                raise
            task = tune.twin_task(task)
            model_kind = "twin"
            sys.stderr.write(f"quad3dof: tune: {', '.join(scenarios)} need the MuJoCo twin (the fast model lacks "
                             "faults, torque pulses, delay, set rotor speeds or Euler-rate AHRS); --model twin\n")
    for name in scenarios:  # one MuJoCo run with the preset weights: a scenario error is the user's, not a refusal
        runner.run_scenario(loader.find(name), controller=args.controller, plan_changes=tune.plan_changes(task),
                            warn=None)
    from quad3dof.interrupt import StopRequest

    stop = StopRequest(f"tune {args.controller}: searching ({args.iterations} iterations of {args.ants} ants); SIGINT "
                       "(Ctrl-C) or SIGTERM ends it after the current iteration and writes the best point so far")
    t0 = time.perf_counter()
    with stop.installed():  # SIGINT/SIGTERM: end the search after this iteration, write the best so far
        outcome = tune.tune(task, ants=args.ants, iterations=args.iterations, tol=args.tol, seed=args.seed,
                            jobs=args.jobs, progress=_tune_progress, should_stop=stop)
        elapsed = time.perf_counter() - t0
        if sys.stderr.isatty():
            sys.stderr.write("\n")  # after the progress bar
        result = outcome.result
        if not math.isfinite(result.fun):
            sys.stderr.write(f"quad3dof: tune: all {result.nfev} candidates were refused (infeasible games, unstable "
                             "sampled loops or diverged runs); no gains file written\n")
            return EXIT_FAILED
        settings = {"seed": args.seed, "ants": args.ants, "iterations": args.iterations, "tol": args.tol}
        if stop.signum is not None:
            settings["interrupted"] = stop.name
        # the winner on MuJoCo, for the recording and the confirmation (skipped once interrupted)
        best_runs = [] if stop.signum is not None or (args.no_record and model_kind != "fast") else \
            tune.scenario_runs(tune.twin_task(task), result.x)
        if model_kind == "fast" and stop.signum is None:  # confirm the winner and a sample on MuJoCo
            winner = (tune.evaluate_fast(task, result.x),  # the search's cost, reproduced
                      sum(tune.run_cost(task, r) for r in best_runs) if best_runs else math.inf)
            settings["confirm"] = [winner] + tune.confirm(task, outcome.searched_sample(args.confirm))
        text = tune.gains_toml(task, result, outcome.best_cost, settings) + _versions_toml()
        out = Path(args.out) if args.out else Path("runs") / "tune" / f"{args.controller}_gains.toml"
        if not args.no_record:  # the recording first: a gains file on disk means both are written
            from quad3dof import recording

            recording.write_tune(out.with_suffix(".rrd"), f"tune/{args.controller}", args.seed, outcome, best_runs,
                                 settings={"task": dataclasses.asdict(task),  # inputs only: no confirm costs
                                           **{k: v for k, v in settings.items() if k != "confirm"}},
                                 versions=_versions())
        outputs.write_text(out, text)
    print(f"tuned {args.controller} on {', '.join(scenarios)} ({args.cost}): best cost {result.fun:.6g} after "
          f"{result.nfev} evaluations in {elapsed:.1f} s ({result.nfev / elapsed:.1f} evaluations/s, {args.jobs} jobs); "
          f"{result.message} -> {out}" + ("" if args.no_record else f" and {out.with_suffix('.rrd')}"))
    if stop.signum is not None:
        sys.stderr.write(f"quad3dof: tune interrupted by {stop.name} after {result.nit} iterations; {out} holds the "
                         "best point so far (complete = false)\n")
        return stop.exit_code
    return EXIT_OK


def cmd_faults(args) -> int:
    import time

    from quad3dof.scenarios import faultmatrix
    from quad3dof.twin import outputs

    if args.jobs < 1:
        raise InputError("--jobs", "an integer >= 1", args.jobs)
    if not args.duration > 0:
        raise InputError("--duration", "a positive duration [s]", args.duration)
    controllers = tuple(dict.fromkeys(args.controller or faultmatrix.MAIN_CONTROLLERS))
    kinds = tuple(dict.fromkeys(args.fault or faultmatrix.MATRIX))
    severities = tuple(dict.fromkeys(args.severity or faultmatrix.LEVELS))
    cell_list = faultmatrix.cells(controllers, kinds, severities, args.duration, args.seed)
    from quad3dof.interrupt import StopRequest

    stop = StopRequest(f"faults: {len(cell_list)} cells in {args.jobs} process{'es' if args.jobs > 1 else ''}; "
                       "SIGINT (Ctrl-C) or SIGTERM starts no more cells and writes the finished ones")
    t0 = time.perf_counter()
    with stop.installed():
        rows = faultmatrix.run(cell_list, args.model, jobs=args.jobs, progress=_progress, should_stop=stop)
    elapsed = time.perf_counter() - t0
    out = Path(args.out) if args.out else Path("runs") / "faults"
    md = faultmatrix.markdown(rows, args.duration, args.seed)
    if stop.signum is not None:
        md = f"**Incomplete: stopped by {stop.name} after {len(rows)} of {len(cell_list)} cells.**\n\n" + md
    outputs.write_text(out / "faults.csv", faultmatrix.to_csv(rows))
    outputs.write_text(out / "faults.md", md)
    settings = {"controllers": list(controllers), "faults": list(kinds), "severities": list(severities),
                "duration_s": args.duration, "seed": args.seed, "fault_start_s": faultmatrix.FAULT_START_S,
                "base_scenario": faultmatrix.BASE_SCENARIO, "bounds_deg": {"held": faultmatrix.HELD_DEG,
                "recovered": faultmatrix.RECOVERED_DEG, "lost": faultmatrix.LOST_DEG}, "model": str(args.model)}
    outputs.write_json(out / "faults.json", {"settings": settings, "versions": _versions(), "cells": rows,
                                            "complete": stop.signum is None, "cells_done": len(rows),
                                            "cells_total": len(cell_list)})
    print(md)
    if stop.signum is not None:
        sys.stderr.write(f"quad3dof: faults interrupted by {stop.name}: {len(rows)} of {len(cell_list)} cells "
                         f"written to {out}/ (complete: false)\n")
        return stop.exit_code
    bad = [r for r in rows if r["verdict"] == "no-effect"]
    print(f"{len(rows)} cells in {elapsed:.1f} s with {args.jobs} jobs -> {out}/")
    for r in bad:
        print(f"  no effect: {r['controller']} {r['kind']} {r['level']}: {r['error']}")
    return EXIT_FAILED if bad else EXIT_OK


def cmd_list(args) -> int:
    from quad3dof.control.names import CONTROLLERS
    from quad3dof.scenarios import loader
    from quad3dof.twin.model import VARIANTS

    from quad3dof.scenarios import comparison

    print("scenarios:")
    for name in loader.names():
        print(f"  {name:12s} {loader.find(name).description}")
    for name in loader.names("comparison"):
        print(f"  {name:12s} {comparison.find(name).description}")
    print("controllers:")
    for name, text in CONTROLLERS.items():
        print(f"  {name:12s} {text}")
    print("variants:")
    for v in VARIANTS:
        print(f"  {v.name:12s} {v.description}")
    return EXIT_OK


def cmd_model(args) -> int:
    from quad3dof.twin import linear, model
    from quad3dof.twin.gamma import TABLE10

    rig = model.build(args.variant, path=args.model)
    hp = linear.hover_physics(rig)
    a_lin, b_lin = linear.linearized(rig)
    info = {"variant": rig.variant, "free": list(rig.free), "inertia_kgm2": hp.inertia.tolist(),
            "pendulum_mgh_nm": list(hp.mgh_nm), "damping_nms": list(hp.damping),
            "rotor_inertia_kgm2": hp.rotor_inertia, "gamma_paper_table10": TABLE10.as_dict(),
            "A_linearized": a_lin.tolist(), "B_linearized": b_lin.tolist(), "state_order": list(linear.STATE_NAMES),
            "input_order": ["L", "M", "N"]}
    if len(rig.free) == 3:
        g = linear.rig_gamma(rig)
        a_an, b_an = linear.analytic(g, hp.mgh_nm, hp.damping)
        info.update({"gamma_model": g.as_dict(), "A_analytic": a_an.tolist(), "B_analytic": b_an.tolist(),
                     "B_max_relative_difference": float(np.abs(b_an - b_lin).max() / np.abs(b_an).max())})
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
        return EXIT_OK
    np.set_printoptions(precision=6, suppress=False, linewidth=120)
    print(f"variant {rig.variant} (free: {', '.join(rig.free)})")
    print(f"inertia about the pivot at zero attitude [kg m^2]:\n{hp.inertia}")
    print(f"pendulum m g h (roll, pitch) [N m]: {hp.mgh_nm[0]:.6g}, {hp.mgh_nm[1]:.6g}")
    if "gamma_model" in info:
        print("Gamma        model (this variant)   paper Table 10")
        for k, v in info["gamma_model"].items():
            print(f"  {k:4s} {v:22.6g} {TABLE10.as_dict()[k]:16.6g}")
        print(f"B rate rows, analytic (eq. 18):\n{b_an[[0, 2, 4]]}")
    print(f"B rate rows, linearized from MuJoCo:\n{b_lin[[0, 2, 4]]}")
    print(f"A rate rows over angles, linearized:\n{a_lin[[0, 2, 4]][:, [1, 3, 5]]}")
    if "B_max_relative_difference" in info:
        print(f"max |B_analytic - B_linearized| / max |B| = {info['B_max_relative_difference']:.2e}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    from quad3dof.control.names import CONTROLLERS, INPUT_UNITS, PRESETS
    from quad3dof.twin.model import MODEL_PATH, VARIANT_NAMES

    p = _Parser(prog="quad3dof", description="MuJoCo digital twin of a 3-DoF gimballed quadrotor rig")
    p.add_argument("--version", action="version", version=f"quad3dof {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    model_opt = _Parser(add_help=False)
    model_opt.add_argument("--model", default=str(MODEL_PATH), help="base MJCF (default: the shipped models/quad3dof.xml)")
    r = sub.add_parser("run", parents=[model_opt], help="run a scenario headless; writes NAME.rrd, NAME.csv, NAME.json")
    r.add_argument("scenario", help="a shipped scenario name (see `quad3dof list`) or a .toml path")
    r.add_argument("--controller")
    r.add_argument("--preset", choices=PRESETS, default="twin")
    r.add_argument("--units", choices=("acceleration", "torque"), default="acceleration",
                   help="read the preset's weights as acceleration (the authors' code) or torque weights")
    r.add_argument("--gammas", default="model", help="design model: model (the variant's Gamma), paper (Table 10) or a FIT.toml")
    r.add_argument("--variant", choices=VARIANT_NAMES)
    r.add_argument("--rate", type=_finite_float("--rate"), help="controller rate [Hz]; must divide the physics rate")
    r.add_argument("--duration", type=_finite_float("--duration"), help="simulated time [s]")
    r.add_argument("--seed", type=_seed)
    r.add_argument("--out", help="output folder (default runs/NAME/)")
    r.add_argument("--no-record", action="store_true", help="skip the .rrd recording")
    r.add_argument("--jobs", type=_int_at_least("--jobs", 1), default=1, help="processes for a comparison")
    r.add_argument("--gains", help="a gains file from quad3dof tune (sets the controller)")
    r.set_defaults(func=cmd_run)
    rp = sub.add_parser("replay", parents=[model_opt], help="drive the twin open loop with a log's rotor commands")
    rp.add_argument("log", help="a CSV rig log (conventions.md schema)")
    rp.add_argument("--variant", choices=VARIANT_NAMES)
    rp.add_argument("--free", help="free axes, e.g. roll,pitch (default: the variant's)")
    rp.add_argument("--out")
    rp.add_argument("--no-record", action="store_true")
    rp.set_defaults(func=cmd_replay)
    g = sub.add_parser("gains", parents=[model_opt], help="print a controller design: gains, poles, spectral radius, margins")
    g.add_argument("--controller", required=True, choices=tuple(CONTROLLERS))
    g.add_argument("--preset", choices=PRESETS, default="twin")
    g.add_argument("--gammas", default="model", help="model, paper or an identified FIT.toml")
    g.add_argument("--variant", choices=VARIANT_NAMES, default="nominal")
    g.add_argument("--rate", type=_finite_float("--rate"), default=50.0, help="controller rate [Hz]")
    g.add_argument("--rd", type=_finite_float("--rd"), help="override R_d of the game (lqir-dg)")
    g.add_argument("--units", choices=INPUT_UNITS, default="acceleration",
                   help="read the weights as acceleration (the authors' code) or torque weights")
    g.add_argument("--gains", help="a gains file from quad3dof tune")
    g.add_argument("--json", action="store_true")
    g.set_defaults(func=cmd_gains)
    idp = sub.add_parser("identify", help="fit the Gamma model (and extras) to logs or to the twin (TRR least squares)")
    idp.add_argument("logs", nargs="*", metavar="LOG", help="CSV rig logs (all axes free)")
    idp.add_argument("--manifest", help="a manifest of [[log]] descriptions (e.g. shared/rig-data/manifest.toml)")
    idp.add_argument("--kind", choices=("open-loop", "closed-loop"), help="select manifest entries by kind")
    idp.add_argument("--match", help="select manifest entries whose file matches this glob")
    idp.add_argument("--extras", help="comma list from cg, viscous, coulomb, motor")
    idp.add_argument("--params", help="initial values (a FIT.toml or a [values] table)")
    idp.add_argument("--twin", action="store_true", help="fit the twin's own Table 9 runs")
    idp.add_argument("--horizon", type=_finite_float("--horizon"),
                     help="fit the S-second-ahead prediction from the measured state (multiple shooting) "
                          "instead of whole-window replays")
    idp.add_argument("--fit", help="comma list of the parameters to fit (default: every one the logs inform); the "
                     "others stay at their start values, e.g. the coupling terms at the model's inertia")
    idp.add_argument("--max-nfev", type=_int_at_least("--max-nfev", 1), default=200,
                     help="residual evaluations per fit stage before it counts as unconverged (default 200)")
    idp.add_argument("--variant", choices=VARIANT_NAMES, help="with --twin (default ideal); the initial model otherwise")
    idp.add_argument("--out", help="write the result TOML here")
    idp.add_argument("--json", action="store_true")
    idp.set_defaults(func=cmd_identify)
    cp = sub.add_parser("compare", help="replay logs open loop on the identified model and score the match")
    cp.add_argument("logs", nargs="*", metavar="LOG")
    cp.add_argument("--manifest")
    cp.add_argument("--kind", choices=("open-loop", "closed-loop"))
    cp.add_argument("--match")
    cp.add_argument("--params", required=True,
                    help="a FIT.toml from quad3dof identify, or `paper` (Table 10) or `authors` (their A/B/C constants)")
    cp.add_argument("--model", choices=("gamma", "twin"), default="gamma")
    cp.add_argument("--horizon", type=_finite_float("--horizon"), help="restart from the log's state every S seconds")
    cp.add_argument("--out")
    cp.add_argument("--no-record", action="store_true")
    cp.add_argument("--json", action="store_true")
    cp.set_defaults(func=cmd_compare)
    cv = sub.add_parser("convert", help="write a described .mat log in the CSV rig-log schema")
    cv.add_argument("log", nargs="?", help="the .mat file")
    cv.add_argument("--describe", help="the manifest that describes it (default: shared/rig-data/manifest.toml)")
    cv.add_argument("--out", help="the CSV file (with --all: the folder)")
    cv.add_argument("--all", action="store_true", help="convert every described log that has rotor commands")
    cv.set_defaults(func=cmd_convert)
    tu = sub.add_parser("tune", help="tune a controller's weights with TCACS on the twin")
    tu.add_argument("--controller", required=True, choices=("lqir-dg", "lqir", "lqr", "pid", "adrc", "dobc"))
    tu.add_argument("--scenario", action="append", help="scenario(s) of the cost (default regulation); repeatable")
    tu.add_argument("--rate", type=_finite_float("--rate"), default=50.0)
    tu.add_argument("--ants", type=_int_at_least("--ants", 2), default=15)
    tu.add_argument("--iterations", type=_int_at_least("--iterations", 1), default=20)
    tu.add_argument("--tol", type=_finite_float("--tol"), default=1e-4)
    tu.add_argument("--seed", type=_seed, default=0)
    tu.add_argument("--jobs", type=_int_at_least("--jobs", 1), default=1)
    tu.add_argument("--cost", default="itse", help="itse (eq. 28) or itae (the authors' weighted ITAE)")
    tu.add_argument("--duration", type=_finite_float("--duration"), help="override the scenarios' duration [s]")
    tu.add_argument("--out", help="the gains file (default runs/tune/CONTROLLER_gains.toml)")
    tu.add_argument("--model", choices=("fast", "twin"), help="search on the compiled loop (default for lqir-dg, "
                    "lqir, lqr with itse) or on MuJoCo")
    tu.add_argument("--confirm", type=_int_at_least("--confirm", 0), default=8,
                    help="searched candidates re-run on MuJoCo besides the winner (fast model)")
    tu.add_argument("--no-record", action="store_true", help="do not write the .rrd next to the gains file")
    tu.set_defaults(func=cmd_tune)
    fa = sub.add_parser("faults", parents=[model_opt], help="the fault matrix: faults x severities x controllers; "
                        "writes faults.csv, faults.json, faults.md")
    fa.add_argument("--controller", action="append", choices=tuple(CONTROLLERS),
                    help="repeatable (default lqir-dg, lqir, lqr, pid, adrc, dobc)")
    fa.add_argument("--fault", action="append", metavar="KIND", help="a fault kind, repeatable (default all)")
    fa.add_argument("--severity", action="append", help="low, medium or high, repeatable (default all three); "
                    "with one --fault also a number in that kind's unit")
    fa.add_argument("--duration", type=_finite_float("--duration"), default=25.0,  # faultmatrix.DEFAULT_DURATION_S
                    help="run length [s] (faults start at 10 s)")
    fa.add_argument("--seed", type=_seed, default=1)
    fa.add_argument("--jobs", type=int, default=1)
    fa.add_argument("--out", help="output folder (default runs/faults/)")
    fa.set_defaults(func=cmd_faults)
    ls = sub.add_parser("list", help="scenarios, controllers, variants")
    ls.set_defaults(func=cmd_list)
    mo = sub.add_parser("model", parents=[model_opt], help="inertia, Gamma, A and B (analytic vs linearized)")
    mo.add_argument("--variant", choices=VARIANT_NAMES, default="nominal")
    mo.add_argument("--json", action="store_true")
    mo.set_defaults(func=cmd_model)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script and of `python -m quad3dof`."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:
        sys.stderr.write(f"quad3dof: error: {exc}\n")
        return EXIT_BAD_INPUT
