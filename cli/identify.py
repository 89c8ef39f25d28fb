"""`quad3dof identify`, `compare` and `convert`: the twin against the rig's logs."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from quad3dof.cli import plots, progress, recording, report, traces
from quad3dof.cli.common import EXIT_FAILED, EXIT_OK, check_out, versions
from quad3dof.identification import fit, manifest, rigfile, scores, workflow
from quad3dof.core import outputs, paths, tomlfile
from quad3dof.core.errors import InputError


def _logs(args) -> list:
    """The logs LOG... and --manifest/--kind/--match name."""
    return workflow.read_logs(args.logs, args.manifest, args.kind, args.match)


def identify(args) -> int:
    """Identify the twin from the logs' windows; print the terms and the fit per family; write the
    rig file and the report."""
    check_out(args.out, folder=False)
    check_out(args.report, folder=False, option="--report")
    logs = _logs(args)
    options = fit.Options(starts=args.starts)
    done = workflow.identify(logs, None if args.validate == "none" else args.validate, args.method, options,
                             progress.StageProgress("identify"))
    result, skipped = done.result, done.skipped
    command = "quad3dof identify " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["identify"] else ""
    doc = rigfile.document(result, skipped, command)
    if args.report:
        report.write(args.report, result, skipped, f"quad3dof: the twin identified from the rig's logs ({args.method})")
    if args.out:
        doc["versions"] = versions()
        tomlfile.write(args.out, doc, "quad3dof identified rig (quad3dof identify); [rig] is what the twin reads, "
                       "[gamma] its reduced model")
    if args.json:
        print(json.dumps(outputs.json_ready(doc), indent=2, sort_keys=True))
        return EXIT_OK
    for path, why in skipped:
        print(f"  left out: {path}: {why}")
    st = result.stage_s
    print(f"identified the twin ({result.method}) on {len(result.train)} windows ({len(result.validate)} held out) in "
          f"{result.elapsed_s:.1f} s (" + ", ".join(f"{k} {v:.1f} s" for k, v in st.items()) + f"; {result.nfev} "
          "evaluations)")
    print("  starts: " + "; ".join(f"{s.origin}: cost {s.cost0:.4g} -> {s.cost:.4g}" for s in result.starts))
    for e in result.estimates:
        held = f"  ({e.reason})" if e.held_by_prior else ""
        print(f"  {e.name:18s} {e.value:12.6g} [{e.low:.4g}, {e.high:.4g}] {e.unit}{held}")
    if result.unpinned:
        print("  what the logs cannot tell (the prior holds it, or two terms trade off):")
        for u in result.unpinned:
            print(f"    {u.text()}")
    fams = doc["scores"]["families"]
    for title, fam in (("training", fams["train"]), ("validation", fams["validate"])):
        for f, axes in fam.items():
            print(f"  {title} {f}: " + ", ".join(
                f"{a} {v:.1f} %" if math.isfinite(v) else f"{a} n/a (a window's fit is not finite: a flat log or a "
                "failed replay)" for a, v in axes.items()))
    for title, windows_, scored in (("training", result.train, result.scores_train),
                                    ("validation", result.validate, result.scores_validate)):
        if windows_:
            print(f"  {title}, {scores.moving_score(scored).text()}")
    if args.out:
        print(f"-> {args.out}")
    return EXIT_OK


def _row(e) -> str:
    """Each free axis's NRMSE fit and RMSE; the fit is n/a where the log does not move (its
    denominator is 0) or the replay failed."""
    return ", ".join((f"{a} {e.fit_percent[a]:.1f} %" if math.isfinite(e.fit_percent[a]) else f"{a} fit n/a")
                     + f" / {e.rmse_deg[a]:.2f} deg" for a in e.fit_percent)


def compare(args) -> int:
    """Replay logs on an identified rig (default: the shipped one, models/rig.toml) and print the
    scores; --out writes compare.json, compare.rrd (unless --no-record) and one PNG per log in png/."""
    check_out(args.out, folder=True)
    logs = _logs(args)
    hook = _impl_factory(args.impl)
    try:
        cmp = workflow.compare(logs, args.params, hook, closed_loop_bands=args.closed_loop_bands)
        figures = hook.figures() if hook is not None else {}
    finally:
        if hook is not None:
            hook.close()
    ol = cmp.open_loop
    result = {**outputs.json_ready(_summary(cmp)), "synchronisation": SYNC, "versions": versions(), "impl": args.impl}
    if hook is not None:
        result["embedded"] = figures
        result["not_rerun_with_impl"] = [{"path": p, "reason": why} for p, why in hook.refused]
    over = over_period(figures)
    if hook is not None:
        result["over_period"] = over
    if args.out:
        out = Path(args.out)
        shown = traces.traces(ol.windows if ol is not None else (), ol.predictions if ol is not None else (),
                              ol.scores if ol is not None else (), cmp.runs, cmp.closed_loop,
                              ol.bands if ol is not None else (), cmp.closed_loop_bands)
        # the folder is this compare's: an earlier one's pages and recording are not left beside it
        stale = sorted((out / "png").glob("*.png")) if (out / "png").is_dir() else []
        stale += [out / "compare.rrd"] if args.no_record and (out / "compare.rrd").exists() else []
        for p in stale:
            p.unlink()
        if stale:
            sys.stderr.write(f"quad3dof: {out}/ held an earlier compare: removed {len(stale)} file(s) "
                             f"({', '.join(p.name for p in stale[:3])}{', ...' if len(stale) > 3 else ''})\n")
        # the PNGs and the recording first: the JSON on disk means all are written
        result["png"] = {}
        for tr in shown:
            with outputs.atomic_path(out / "png" / f"{tr.name}.png") as tmp:
                tmp.write_bytes(plots.compare_png(tr))
            result["png"][tr.source] = f"png/{tr.name}.png"
        if not args.no_record:
            result["recording_id"] = recording.write_compare(
                out / "compare.rrd", "compare", shown,
                settings={"params": cmp.rig, "logs": [tr.source for tr in shown]}, versions=result["versions"])
        outputs.write_json(out / "compare.json", result)
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True))
        return EXIT_FAILED if over else EXIT_OK
    _print_compare(cmp, args, hook, figures, over)
    if args.out:
        print(f"-> {args.out}/")
    return EXIT_FAILED if over else EXIT_OK


def _print_compare(cmp, args, hook, figures: dict, over: list) -> None:
    """The scores as text: the open-loop windows under their header, then the closed-loop re-runs."""
    ol = cmp.open_loop
    if ol is not None:
        for sk in ol.skipped:
            print(f"  left out: {sk.path}: {sk.reason}")
        print(f"open-loop replay on the twin of {cmp.rig}, each window from its start (identification/windows.py):")
        print(f"  synchronised to each log: {SYNC}")
        for i, (w, e) in enumerate(zip(ol.windows, ol.scores)):
            band = "" if not ol.band_coverage_90 else "; in its 90 % band: " + ", ".join(
                f"{a} {v:.0%}" for a, v in ol.band_coverage_90[i].items())
            print(f"    {e.path} ({e.window_s[0]:.2f}-{e.window_s[1]:.2f} s, ended by {w.ended_by}): {_row(e)}{band}")
        print(f"  {scores.moving_score(ol.scores).text()}")
        summary = _band_summary(ol)
        if summary is not None:
            print(f"  90 % prediction bands ({summary['draws']} twins drawn from the rig file's posterior, seed "
                  f"{summary['seed']}): {summary['coverage_mean']:.0%} of the logged samples inside, on average over "
                  f"{summary['axes']} free axes")
        else:
            print("  no prediction bands: the rig file has no posterior ([identification.posterior])")
    refused = dict(hook.refused) if hook is not None else {}
    chain = "" if hook is None else f" through its exported chain ({args.impl})"
    cover = _closed_loop_cover(cmp)
    if args.closed_loop_bands and cmp.closed_loop and not cover:
        print("  no closed-loop bands: the rig file has no posterior ([identification.posterior])")
    for c in cmp.closed_loop:
        band = "" if c.score.path not in cover else "; in its 90 % band: " + ", ".join(
            f"{a} {v:.0%}" for a, v in cover[c.score.path].items())
        print(f"  closed loop on the twin of {cmp.rig}{chain}, from motors-on: {c.score.path} ({c.status}): "
              f"{_row(c.score)}{band}")
        for axis, pair in c.response.items():
            print(f"    {axis}, log / twin: {_response_text(pair['log'], pair['twin'])}")
        fig = figures.get(c.score.path)
        if fig is not None and fig["cycles_per_step_max"] is not None:
            print(f"    {fig['cycles_per_step_max']} cycles worst step ({fig['step_ms_at_16mhz']:.2f} ms at 16 MHz of "
                  f"{fig['period_ms']:g} ms), flash {fig['flash_bytes']} B, RAM {fig['ram_bytes']} B")
    for sk in cmp.closed_loop_skipped:
        if sk.path in refused:
            print(f"  not re-run with --impl {args.impl}: {sk.path}: {sk.reason}")
        else:
            print(f"  not re-run: {sk.path}: {sk.reason}")
    for line in over:
        print(f"  worst step longer than the log's period: {line}")


def _response_text(log, twin) -> str:
    """One axis's closed-loop measures, log against twin: the medians over its set-point steps,
    the steady-state offset, the limit cycle."""
    import statistics

    never = {"rise_time_s": "never rose to 90 %", "settling_time_s": "not settled within its hold"}

    def med(r, name: str, unit: str, spec: str) -> str:
        vals = [getattr(s, name) for s in r.steps]
        known = [v for v in vals if v is not None and math.isfinite(v)]
        if not known:
            return never.get(name, "-") if vals else "-"
        text = f"{statistics.median(known):{spec}}{unit}"
        return text if len(known) == len(vals) else f"{text} ({len(vals) - len(known)} {never.get(name, 'n/a')})"

    def cycle(r) -> str:
        lc = r.limit_cycle
        return "none" if lc is None else f"{lc.amplitude_deg:.2f} deg every {lc.period_s:.2f} s"

    parts = []
    if log.steps:
        parts.append(f"{len(log.steps)} steps, median overshoot {med(log, 'overshoot_percent', ' %', '.0f')} / "
                     f"{med(twin, 'overshoot_percent', ' %', '.0f')}, rise {med(log, 'rise_time_s', ' s', '.2f')} / "
                     f"{med(twin, 'rise_time_s', ' s', '.2f')}, settling {med(log, 'settling_time_s', ' s', '.2f')} / "
                     f"{med(twin, 'settling_time_s', ' s', '.2f')}")
    parts.append(f"offset {log.offset_deg:+.2f} / {twin.offset_deg:+.2f} deg")
    parts.append(f"limit cycle {cycle(log)} / {cycle(twin)}")
    return "; ".join(parts)


def _summary(cmp: workflow.Comparison) -> dict:
    """compare's JSON: the rig, the open-loop windows and scores, the closed-loop scores."""
    ol = cmp.open_loop
    cover = _closed_loop_cover(cmp)
    return {"params": cmp.rig,
            "open_loop": None if ol is None else {
                "logs": [s | {"ended_by": w.ended_by} | ({"band_coverage_90": ol.band_coverage_90[i]}
                                                         if ol.band_coverage_90 else {})
                         for i, (w, s) in enumerate(zip(ol.windows, (outputs.json_ready(x) for x in ol.scores)))],
                "band": _band_summary(ol),
                "skipped": [outputs.json_ready(x) for x in ol.skipped],
                "moving_axes": outputs.json_ready(scores.moving_score(ol.scores))},
            "closed_loop": [outputs.json_ready(c) | ({"band_coverage_90": cover[c.score.path]}
                                                     if c.score.path in cover else {})
                            for c in cmp.closed_loop],
            "closed_loop_skipped": [outputs.json_ready(x) for x in cmp.closed_loop_skipped],
            "closed_loop_scored_from": "motors-on (identification/compare.py)"}


def _closed_loop_cover(cmp: workflow.Comparison) -> dict[str, dict[str, float]]:
    """Each closed-loop re-run's band coverage per free axis, by log path (empty without bands)."""
    return {r.log.source: c for r, c in zip(cmp.runs, cmp.closed_loop_band_coverage_90)}


def _band_summary(ol) -> dict | None:
    """The open-loop bands' mean coverage over every window's free axes, or None without bands."""
    from quad3dof.identification import bands

    values = [v for c in ol.band_coverage_90 for v in c.values() if math.isfinite(v)]
    if not values:
        return None
    return {"level": bands.LEVEL, "draws": bands.DRAWS, "seed": bands.SEED, "axes": len(values),
            "coverage_mean": float(sum(values) / len(values)),
            "source": "an ensemble of twins drawn from the rig file's posterior (identification/bands.py)"}


def over_period(figures: dict[str, dict]) -> list[str]:
    """The re-runs (log path -> `embedded` figures) whose worst step at 16 MHz is longer than the
    log's period, one line each with both numbers: that chain would not keep the rig's rate on the
    board (compare reports it and exits 1; the re-run is still written)."""
    return [f"{path}: {fig['step_ms_at_16mhz']:.3f} ms ({fig['cycles_per_step_max']} cycles) > {fig['period_ms']:g} ms"
            for path, fig in sorted(figures.items())
            if fig.get("cycles_per_step_max") is not None and fig["step_ms_at_16mhz"] > fig["period_ms"]]


#: what a replay takes from the log's rows before its start (identification.logs, windows)
SYNC = ("the gyro bias (from the static second before motors-on, or from the angle increments of a CSV log) is "
        "removed from the rates; the replay starts from the measured angles and the bias-corrected Euler rates of a "
        "quadratic over the 5 rows around the start, the rotor speeds from the command history")


def _impl_factory(impl: str):
    """compare --impl sil/pil: the closed-loop re-runs' commander hook (each log's rig chain exported
    as C); the tools are looked up (exit 2 naming a missing one) before anything is simulated."""
    if impl == "python":
        return None
    from quad3dof.embedded import commander, rig_logs
    from quad3dof.control import rig_chain

    commander.require_tools(impl)
    return rig_logs.Factory(impl, rig_chain.ESC_RPM, (f"quad3dof compare --impl {impl}",))


def _default_manifest(log: str | None) -> Path:
    """Without --describe: the nearest manifest.toml above the log, else the shared rig's
    (`core.paths.shared_manifest`: $QUAD3DOF_SHARED, or shared/ beside the checkout)."""
    candidates = [d / "manifest.toml" for d in Path(log).resolve().parents] if log else []
    candidates.append(paths.shared_manifest())
    for c in candidates:
        if c.is_file():
            return c
    raise InputError("--describe", f"a manifest TOML (none above the log, none at {paths.shared_manifest()}; "
                     f"${paths.SHARED_ENV} names the shared data folder)", "missing")


def convert(args) -> int:
    """Write described .mat logs in the CSV rig-log schema."""
    if not args.all and (not args.log or not args.out):
        missing = " and ".join(x for x, given in (("LOG.mat", args.log or args.all), ("--out", args.out)) if not given)
        raise InputError("convert", "LOG.mat --out LOG.csv ([--describe MANIFEST.toml]), or --all --out DIR",
                         f"no {missing}")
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
