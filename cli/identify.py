"""`quad3dof identify`, `compare` and `convert`: the twin against the rig's logs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from quad3dof.cli import plots, recording, report, traces
from quad3dof.cli.common import EXIT_FAILED, EXIT_OK, check_out, versions
from quad3dof.identification import fit, manifest, scores, twin_fit, workflow
from quad3dof.scenarios import executors
from quad3dof.twin import outputs, tomlfile
from quad3dof.twin.errors import InputError

#: the Gamma fit's default evaluation budget (the parser's --max-nfev default)
GAMMA_MAX_NFEV = 200
#: the shared real-rig manifest beside a checkout (shared/ next to the repository)
REPO_SHARED_MANIFEST = Path(__file__).resolve().parent.parent.parent / "shared" / "rig-data" / "manifest.toml"


def _logs(args) -> list:
    """The logs LOG... and --manifest/--kind/--match name (a .mat LOG needs the --manifest describing it)."""
    mats = [p for p in args.logs if Path(p).suffix.lower() == ".mat"]
    if mats and not args.manifest:
        raise InputError(mats[0], "a .mat log named with --manifest (its layout lives there)", "no --manifest")
    return workflow.read_logs(args.logs, args.manifest, args.kind, args.match)


def _names(text: str | None) -> tuple[str, ...] | None:
    return None if text is None else tuple(s.strip() for s in text.split(",") if s.strip())


def _identify_twin(args) -> int:
    """Identify the MuJoCo twin; print the terms and the fit per family; write the rig file."""
    logs = _logs(args)
    with executors.open_executor(args.scheduler, args.jobs) as ex:
        try:
            fitted, skipped = workflow.identify_twin(logs, None if args.validate == "none" else args.validate,
                                                     args.starts, seed=args.seed if args.seed is not None else 0,
                                                     bootstrap=args.bootstrap, jobs=args.jobs, executor=ex)
        except executors.Lost as exc:  # a fit or a bootstrap without all its starts or resamples is not written
            sys.stderr.write(f"quad3dof: identify: {exc.reason}; nothing written\n")
            return EXIT_FAILED
    doc = twin_fit.document(fitted, skipped)
    if args.report:
        report.write(args.report, fitted, skipped, "quad3dof: the MuJoCo twin identified from the rig's logs")
    if args.out:
        doc["versions"] = versions()
        doc["fit"]["command"] = "quad3dof identify " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["identify"] else ""
        tomlfile.write(args.out, doc, "quad3dof identified rig (quad3dof identify --model twin); [rig] is what the "
                       "twin reads")
    if args.json:  # the logs left out are in its "skipped"
        print(json.dumps(outputs.json_ready(doc), indent=2, sort_keys=True))
        return EXIT_OK
    for path, why in skipped:
        print(f"  left out: {path}: {why}")
    print(f"identified the twin's {len(twin_fit.TERMS)} terms on {len(fitted.train)} windows in "
          f"{fitted.elapsed_s:.1f} s "
          f"({fitted.nfev} evaluations, starts ending at cost {', '.join(f'{c:.4g}' for c in fitted.starts)})")
    boot = fitted.bootstrap
    if boot is not None:
        print(f"  run-level bootstrap: {boot.resamples} resamples of the training windows (seed {boot.seed}, "
              f"{boot.max_nfev} evaluations each, {boot.capped} ended by that budget, {boot.elapsed_s:.1f} s), "
              "5-95 % in brackets")
    held = {h.name: h for h in fitted.held}
    for e in fitted.terms:
        if e.name in held:
            print(f"  {e.name:18s} {held[e.name].text}")
            continue
        flag = f"  (not identifiable on its own: {e.reason})" if e.reason else ""
        span = boot.interval(e.name) if boot is not None else None
        within = f" [{span[0]:.4g}, {span[1]:.4g}]" if span else ""
        print(f"  {e.name:18s} {e.value:12.6g} +- {e.ci95:9.3g} {e.unit}{within}{flag}")
    fams = [("training", doc["families"]["train"]), ("validation", doc["families"]["validate"])]
    if "before_hold" in doc:
        fams += [("before holding, training", doc["before_hold"]["families"]["train"]),
                 ("before holding, validation", doc["before_hold"]["families"]["validate"])]
    for title, fam in fams:
        for f, axes in fam.items():
            print(f"  {title} {f}: " + ", ".join(f"{a} {v:.1f} %" for a, v in axes.items()))
    for title, windows_, scored in (("training", fitted.train, fitted.scores_train),
                                    ("validation", fitted.validate, fitted.scores_validate)):
        if windows_:
            print(f"  {title}, {scores.moving_score(scored).text()}")
    if args.out:
        print(f"-> {args.out}")
    return EXIT_OK


def identify(args) -> int:
    """Fit the Gamma model (or the twin: --model twin); print the parameters and the fit per log;
    write the parameter file."""
    check_out(args.out, folder=False)
    check_out(args.report, folder=False, option="--report")
    gamma_options = [flag for flag, given in (("--twin", args.twin), ("--extras", args.extras),
                                               ("--params", args.params), ("--horizon", args.horizon),
                                               ("--fit", args.fit), ("--max-nfev", args.max_nfev is not None)) if given]
    if args.model == "twin" and gamma_options:
        raise InputError(gamma_options[0], "no Gamma-model option with --model twin", "given")
    if args.report and gamma_options:
        raise InputError("--report", "the twin's identification (the Gamma fit has no report)", "a Gamma option")
    twin_only = [flag for flag, given in (("--bootstrap", args.bootstrap), ("--jobs", args.jobs != 1),
                                          ("--seed", args.seed is not None), ("--scheduler", args.scheduler))
                 if given]
    if twin_only and (gamma_options or args.model == "gamma"):
        raise InputError(twin_only[0], "the twin's identification (the Gamma fit has no bootstrap, seed or jobs)",
                         "a Gamma option")
    if (args.model or ("gamma" if gamma_options else "twin")) == "twin":
        return _identify_twin(args)
    logs = () if args.twin else tuple(_logs(args))
    if args.twin and (args.logs or args.manifest):
        raise InputError("--twin", "no LOG or --manifest with --twin (it makes its own logs)", "both")
    req = workflow.IdentifyRequest(logs=logs, extras=_names(args.extras) or (), params_file=args.params,
                                   twin=args.twin, variant=args.variant, horizon_s=args.horizon,
                                   fit_names=_names(args.fit), max_nfev=args.max_nfev or GAMMA_MAX_NFEV)
    try:
        rep = workflow.identify(req)
    except fit.FitError as exc:
        sys.stderr.write(f"quad3dof: identification failed: {exc}\n")
        return EXIT_FAILED
    if args.out:
        doc = rep.document()
        doc["versions"] = versions()
        tomlfile.write(args.out, doc, "quad3dof identification result (quad3dof identify)")
    if args.json:
        print(json.dumps(outputs.json_ready(rep.summary()), indent=2, sort_keys=True))
        return EXIT_OK
    r = rep.result
    print(f"identified {len(r.parameters)} parameters from {len(rep.logs)} logs in {rep.elapsed_s:.2f} s "
          f"({r.nfev} evaluations; b = {r.b_fixed[0]:.6g} held fixed, from {r.b_fixed[1]})")
    for path, why in r.skipped:
        print(f"  left out: {path}: {why}")
    for p in r.parameters:
        truth = f"  [model {rep.truth[p.name]:.6g}]" if p.name in rep.truth else ""
        flag = "" if p.identifiable else f"  (not identifiable on its own: {p.reason})"
        print(f"  {p.name:10s} {p.value:12.6g} +- {p.ci95:9.3g} {p.unit}{truth}{flag}")
    for e in r.per_log:
        fitp = ", ".join(f"{a} {v:.1f} %" for a, v in e.fit_percent.items())
        print(f"  {e.path}: fit {fitp}")
    if args.out:
        print(f"-> {args.out}")
    return EXIT_OK


def _row(e) -> str:
    return ", ".join(f"{a} {e.fit_percent[a]:.1f} % / {e.rmse_deg[a]:.2f} deg" for a in e.fit_percent)


def compare(args) -> int:
    """Replay logs on a parameter set and print the scores; --out writes compare.json, compare.rrd
    (unless --no-record) and one PNG per log in png/."""
    check_out(args.out, folder=True)
    logs = _logs(args)
    hook = _impl_factory(args.impl)
    try:
        report, replayed, preds, runs = workflow.compare(logs, args.params, args.model, args.horizon, hook)
        figures = hook.figures() if hook is not None else {}
    finally:
        if hook is not None:
            hook.close()
    result = {**outputs.json_ready(report), "synchronisation": SYNC, "versions": versions()}
    result["impl"] = args.impl
    if hook is not None:
        result["embedded"] = figures
        result["not_rerun_with_impl"] = [{"path": p, "reason": why} for p, why in hook.refused]
    over = over_period(figures)
    if hook is not None:
        result["over_period"] = over
    if args.out:
        out = Path(args.out)
        ol = report.open_loop
        shown = traces.traces(replayed, preds, ol.model if ol is not None else args.model,
                              ol.logs if ol is not None else (), runs, report.closed_loop)
        # the PNGs and the recording first: the JSON on disk means all are written
        result["png"] = {}
        for tr in shown:
            with outputs.atomic_path(out / "png" / f"{tr.name}.png") as tmp:
                tmp.write_bytes(plots.compare_png(tr))
            result["png"][tr.source] = f"png/{tr.name}.png"
        if not args.no_record:
            result["recording_id"] = recording.write_compare(
                out / "compare.rrd", "compare", shown,
                settings={"params": str(args.params), "model": args.model, "logs": [tr.source for tr in shown],
                          "horizon_s": args.horizon}, versions=result["versions"])
        outputs.write_json(out / "compare.json", result)
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True))
        return EXIT_FAILED if over else EXIT_OK
    refused = dict(hook.refused) if hook is not None else {}
    chain = "" if hook is None else f" through its exported chain ({args.impl})"
    for c in report.closed_loop:
        print(f"  closed loop on the {report.closed_loop_twin} twin{chain}: {c.score.path} ({c.status}): "
              f"{_row(c.score)}")
        fig = figures.get(c.score.path)
        if fig is not None and fig["cycles_per_step_max"] is not None:
            print(f"    {fig['cycles_per_step_max']} cycles worst step ({fig['step_ms_at_16mhz']:.2f} ms at 16 MHz of "
                  f"{fig['period_ms']:g} ms), flash {fig['flash_bytes']} B, RAM {fig['ram_bytes']} B")
    for sk in report.closed_loop_skipped:
        if sk.path in refused:
            print(f"  not re-run with --impl {args.impl}: {sk.path}: {sk.reason}")
        else:
            print(f"  not re-run: {sk.path}: {sk.reason}")
    for line in over:
        print(f"  worst step longer than the log's period: {line}")
    ol = report.open_loop
    if ol is None:
        return EXIT_FAILED if over else EXIT_OK
    for sk in ol.skipped:
        print(f"  left out: {sk.path}: {sk.reason}")
    print(f"open-loop replay on the {ol.model} model with {args.params}:")
    print(f"  synchronised to each log: {SYNC}")
    ahead = f"{ol.horizon_s:g} s ahead" if ol.horizon_s else ""
    for scored_logs, title in ((ol.logs, "open loop"), (ol.horizon_logs, ahead)):
        if not title:
            continue
        print(f"  {title}:")
        for e in scored_logs:
            print(f"    {e.path}: {_row(e)}")
    return EXIT_FAILED if over else EXIT_OK


def over_period(figures: dict[str, dict]) -> list[str]:
    """The re-runs (log path -> `embedded` figures) whose worst step at 16 MHz is longer than the
    log's period, one line each with both numbers: that chain would not keep the rig's rate on the
    board (compare reports it and exits 1; the re-run is still written)."""
    return [f"{path}: {fig['step_ms_at_16mhz']:.3f} ms ({fig['cycles_per_step_max']} cycles) > {fig['period_ms']:g} ms"
            for path, fig in sorted(figures.items())
            if fig.get("cycles_per_step_max") is not None and fig["step_ms_at_16mhz"] > fig["period_ms"]]


#: what a replay takes from the log's rows before its start (identification.logs, windows)
SYNC = ("the gyro bias measured over the static second before motors-on is removed from the rates; the replay "
        "starts from the measured angles and the mean bias-corrected Euler rate of the rows around the start")


def _impl_factory(impl: str):
    """compare --impl sil/pil: the closed-loop re-runs' commander hook (each log's rig chain exported
    as C); the tools are looked up (exit 2 naming a missing one) before anything is simulated."""
    if impl == "python":
        return None
    from quad3dof.embedded import commander, rig_logs
    from quad3dof.identification import rig_chain

    commander.require_tools(impl)
    return rig_logs.Factory(impl, rig_chain.ESC_RPM, (f"quad3dof compare --impl {impl}",))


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


def convert(args) -> int:
    """Write described .mat logs in the CSV rig-log schema."""
    if not args.all and (not args.log or not args.out):
        raise InputError("convert", "LOG.mat --describe MANIFEST.toml --out LOG.csv (or --all)", "missing arguments")
    describe = Path(args.describe) if args.describe else _default_manifest(args.log)
    if args.all:
        out_dir = Path(args.out or "runs/converted")
        check_out(out_dir, folder=True)
        texts, skipped = manifest.convert_all(describe)
        for rel, text in texts:
            outputs.write_text(out_dir / rel, text)
        print(f"converted {len(texts)} logs -> {out_dir}/; skipped {len(skipped)} without rotor commands")
        return EXIT_OK
    check_out(args.out, folder=False)
    log = manifest.read_described(describe, [args.log])[0]
    if log.omega_rpm is None:
        raise InputError(f"{args.log}", "rotor commands (the CSV schema needs omega1..4)", "a log without them")
    outputs.write_text(args.out, log.to_csv_text())
    print(f"{args.log} -> {args.out} ({len(log.t_s)} rows, free {','.join(log.free)})")
    return EXIT_OK
