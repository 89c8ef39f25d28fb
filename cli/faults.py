"""`quad3dof faults`: the fault matrix (faults x severities x controllers)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from quad3dof.cli.common import EXIT_FAILED, EXIT_OK, check_out, versions
from quad3dof.cli.interrupt import StopRequest
from quad3dof.cli.progress import Progress
from quad3dof.scenarios import executors, faultmatrix
from quad3dof.core import outputs

DEFAULT_OUT = Path("runs") / "fault-matrix"  # not runs/faults/: that is `quad3dof run faults`'s folder


def faults(args) -> int:
    """Run the cells, write faults.csv, faults.md, faults.png (the heat map) and faults.json, print the table."""
    check_out(args.out, folder=True)
    controllers = tuple(dict.fromkeys(args.controller or faultmatrix.MAIN_CONTROLLERS))
    kinds = tuple(dict.fromkeys(args.fault or faultmatrix.MATRIX))
    severities = tuple(dict.fromkeys(args.severity or faultmatrix.LEVELS))
    cell_list = faultmatrix.cells(controllers, kinds, severities, args.duration, args.seed)
    n = len(cell_list)
    progress = Progress("cells")
    t0 = time.perf_counter()
    lost = None
    with executors.open_executor(args.scheduler, args.jobs) as ex:
        where = ex.describe()
        stop = StopRequest(f"faults: {n} cells {where}; "
                           "SIGINT (Ctrl-C) or SIGTERM starts no more cells and writes the finished ones")
        with stop.installed():
            try:
                rows = faultmatrix.run(cell_list, args.model_path, progress=progress, should_stop=stop, executor=ex)
            except executors.Lost as exc:  # the finished cells are written, complete: false
                rows, lost = exc.results, exc.reason
    progress.close()
    elapsed = time.perf_counter() - t0
    out = Path(args.out) if args.out else DEFAULT_OUT
    md = faultmatrix.markdown(rows, args.duration, args.seed)
    if lost:
        md = f"**Incomplete: the cluster was lost ({lost}) after {len(rows)} of {n} cells.**\n\n" + md
    elif stop.signum is not None:
        md = f"**Incomplete: stopped by {stop.name} after {len(rows)} of {n} cells.**\n\n" + md
    outputs.write_text(out / "faults.csv", faultmatrix.to_csv(rows))
    outputs.write_text(out / "faults.md", md)
    if rows:
        from quad3dof.cli import plots  # Pillow, after the cells

        with outputs.atomic_path(out / "faults.png") as tmp:
            tmp.write_bytes(plots.fault_matrix_png(rows))
    else:  # no cell finished: no picture, and not an earlier run's beside these tables
        (out / "faults.png").unlink(missing_ok=True)
    settings = faultmatrix.settings(controllers, kinds, severities, args.duration, args.seed, args.model_path)
    outputs.write_json(out / "faults.json", {"settings": settings, "versions": versions(), "cells": rows,
                                            "complete": stop.signum is None and lost is None, "cells_done": len(rows),
                                            "cells_total": n})
    print(md)
    if lost:
        sys.stderr.write(f"quad3dof: faults: {lost}; {len(rows)} of {n} cells written to {out}/ (complete: false)\n")
        return EXIT_FAILED
    if stop.signum is not None:
        sys.stderr.write(f"quad3dof: faults interrupted by {stop.name}: {len(rows)} of {n} cells "
                         f"written to {out}/ (complete: false)\n")
        return stop.exit_code
    bad = [r for r in rows if r["verdict"] == "no-effect"]
    print(f"{len(rows)} cells in {elapsed:.1f} s {where} -> {out}/")
    for r in bad:
        print(f"  no effect: {r['controller']} {r['kind']} {r['level']}: {r['error']}")
    return EXIT_FAILED if bad else EXIT_OK
