"""Soak: one long simulated run per controller on the nominal twin (regulation, AHRS noise on).

    python bench/soak.py [--hours 1] [--controller NAME ...] [--window-min 10] [--tracemalloc] [--json FILE]

Per controller it reports the wall time, whether any value of the trajectory is not finite,
the warnings seen (Python warnings are errors during the run; the runner's design warnings
and any MuJoCo warning file count too), the RMS attitude error per window (so that a drift
is visible: the last window is compared with the first), and memory: the resident set size
at the start, at every window boundary and at the end, against what the loop must hold.

Memory, expected: `loop.simulate` preallocates its arrays for the whole run, 321 bytes per
tick (t, set-points, AHRS noise, rotor and torque disturbances, true and measured state,
commanded and actual rotor speeds, torque commands, a saturation flag); at 50 Hz a one-hour
run is 180 000 ticks, 57.8 MB.  The noise, set-points and disturbances are written up front,
the other 185 bytes per tick as the run goes, so the resident size grows by 185 bytes per
tick while it runs (5.6 MB per 10-minute window) and by nothing else unless something leaks.
Each controller runs in a fresh process, so its resident size is its own.
The report gives that growth from the first to the last tick, measured and expected (the
per-window steps scatter by a few MB around it: the allocator and the kernel page in and
trim in lumps); a leak of 100 bytes per tick would add 18 MB over the hour.  `--tracemalloc` also
traces Python allocations (about 3x slower): the traced size must stay flat across windows
(the arrays are allocated once, before the first tick) and its peak near the expected size.

The first minute (at most half a window) is left out of the first window's statistics
(the scenario starts 10 deg off and settles within its 30 s).  The RMS of a window is over
the three axes' errors (set-point minus true attitude) [deg].  Drift is judged on the
windows after the first (a slow controller may still be settling in the first ten
minutes, and an error that shrinks is not a drift): every later window within 10 % of the
second.  The ratio last / first is reported too.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import io
import math
import multiprocessing
import os
import sys
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

from quad3dof.control.registry import NAMES as CONTROLLERS
from quad3dof.scenarios import loader, runner
from quad3dof.core import outputs
from quad3dof.twin.units import DEG_PER_RAD

#: bytes per tick that simulate() preallocates, and the part of it written tick by tick
BYTES_PER_TICK = 8 * (1 + 3 + 6 + 4 + 3) + 8 * (6 + 6 + 4 + 4 + 3) + 1 + 8  # + clip_rpm (zeros, written when clipped)
BYTES_PER_TICK_WRITTEN = 8 * (6 + 6 + 4 + 4 + 3) + 1
SKIP_S = 60.0
DRIFT_TOLERANCE = 0.10
RSS_SLACK_MB = 10.0


def rss_bytes() -> int:
    """Resident set size of this process [bytes] (Linux /proc; else the peak from getrusage)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


class Probe:
    """A `should_stop` that never stops: it records memory at every window boundary."""

    def __init__(self, ticks_per_window: int, trace: bool, n: int) -> None:
        self.every, self.trace, self.n, self.k = ticks_per_window, trace, n, 0
        self.samples: list[dict] = []  # at ticks 0, every, 2 every, ..., the last tick, after the run

    def sample(self, k: int) -> None:
        s = {"tick": k, "rss_mb": rss_bytes() / 1e6}
        if self.trace:
            s["traced_mb"] = tracemalloc.get_traced_memory()[0] / 1e6
        self.samples.append(s)

    def __call__(self) -> bool:
        if self.k % self.every == 0 or self.k == self.n - 1:
            self.sample(self.k)
        self.k += 1
        return False


def soak(controller: str, hours: float, window_min: float, trace: bool) -> dict:
    sc = loader.find("regulation")
    duration = hours * 3600.0
    rate = sc.plan.rate_hz
    n = int(round(duration * rate))
    per_window = int(round(window_min * 60.0 * rate))
    probe = Probe(per_window, trace, n)
    design_warnings = io.StringIO()
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT in the working directory
        try:
            if trace:
                tracemalloc.start()
            rss0 = rss_bytes()
            t0 = time.perf_counter()
            error = None
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                try:
                    res = runner.run_scenario(sc, controller=controller, warn=design_warnings,
                                              plan_changes={"duration_s": duration, "record_poses": False},
                                              should_stop=probe)
                except Exception as exc:  # a warning turned error, or anything else: reported, not hidden
                    res, error = None, f"{type(exc).__name__}: {exc}"
            wall = time.perf_counter() - t0
            probe.sample(probe.k)
            peak = tracemalloc.get_traced_memory()[1] if trace else None
            if trace:
                tracemalloc.stop()
            mujoco_log = (Path(tmp) / "MUJOCO_LOG.TXT").read_text() if (Path(tmp) / "MUJOCO_LOG.TXT").exists() else ""
        finally:
            os.chdir(cwd)
    out = {"controller": controller, "simulated_s": duration, "ticks_planned": n, "wall_s": wall,
           "realtime_factor": duration / wall, "error": error,
           "warnings": [w for w in design_warnings.getvalue().splitlines() if w]
           + ([f"MUJOCO_LOG.TXT: {mujoco_log.strip()}"] if mujoco_log else []) + ([error] if error else []),
           "rss_start_mb": rss0 / 1e6, "memory": probe.samples,
           "expected_preallocated_mb": BYTES_PER_TICK * n / 1e6,
           "expected_rss_growth_per_window_mb": BYTES_PER_TICK_WRITTEN * per_window / 1e6}
    if trace:
        out["tracemalloc_peak_mb"] = peak / 1e6
    if res is None:
        return out
    traj = res.trajectory
    arrays = {f.name: getattr(traj, f.name) for f in dataclasses.fields(traj)
              if isinstance(getattr(traj, f.name), np.ndarray)}
    out.update(status=res.status, ticks=len(traj.t_s),
               non_finite={k: int(np.size(v) - np.count_nonzero(np.isfinite(v))) for k, v in arrays.items()
                           if v.dtype.kind == "f"})
    err = (traj.ref - traj.state[:, :3]) * DEG_PER_RAD
    err[:, 2] = (err[:, 2] + 180.0) % 360.0 - 180.0
    windows = []
    for w in range(int(math.ceil(len(err) / per_window))):
        a = w * per_window + (min(int(SKIP_S * rate), per_window // 2) if w == 0 else 0)
        e = err[a:(w + 1) * per_window]
        windows.append({"from_s": a / rate, "to_s": min(len(err), (w + 1) * per_window) / rate,
                        "rms_deg": float(np.sqrt(np.mean(e**2))),
                        "rms_axes_deg": [float(v) for v in np.sqrt(np.mean(e**2, axis=0))],
                        "max_abs_deg": float(np.abs(e).max())})
    out["windows"] = windows
    out["last_over_first"] = windows[-1]["rms_deg"] / windows[0]["rms_deg"]
    later = [w["rms_deg"] / windows[1]["rms_deg"] for w in windows[1:]] if len(windows) > 1 else [1.0]
    out["later_over_second"] = [min(later), max(later)]
    # growth over whole windows, from the first boundary after tick 0 (the first window also pages in the
    # loop's code paths and the commander's first allocations)
    bounds = [s["rss_mb"] for s in probe.samples if s["tick"] % per_window == 0 and 0 < s["tick"] < n]
    growth = np.diff(bounds) if len(bounds) > 1 else np.zeros(0)
    out["rss_growth_per_window_mb"] = [float(g) for g in growth]
    ticks = [s for s in probe.samples if s["tick"] < n]
    out["rss_growth_run_mb"] = ticks[-1]["rss_mb"] - ticks[0]["rss_mb"]
    out["expected_rss_growth_run_mb"] = BYTES_PER_TICK_WRITTEN * n / 1e6
    if trace:
        traced = [s["traced_mb"] for s in probe.samples[1:-1]]  # first window boundary to the last tick
        out["traced_growth_mb"] = float(traced[-1] - traced[0]) if traced else 0.0
    out["ok"] = (error is None and not out["warnings"] and not any(out["non_finite"].values())
                 and len(traj.t_s) == n and max(abs(v - 1.0) for v in later) <= DRIFT_TOLERANCE
                 and out["rss_growth_run_mb"] <= out["expected_rss_growth_run_mb"] + RSS_SLACK_MB)
    return out


def table(results: list[dict]) -> str:
    lines = ["| controller | wall [s] | x real time | non-finite | warnings | RMS first / last window [deg] | last/first "
             "| later windows / second "
             "| RSS at the first / last tick [MB] | RSS growth over the run, measured / expected [MB] | ok |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        if "windows" not in r:
            lines.append(f"| {r['controller']} | {r['wall_s']:.1f} | | | {'; '.join(r['warnings'])} | | | | | | no |")
            continue
        lines.append(f"| {r['controller']} | {r['wall_s']:.1f} | {r['realtime_factor']:.0f} | "
                     f"{sum(r['non_finite'].values())} | {len(r['warnings'])} | "
                     f"{r['windows'][0]['rms_deg']:.4f} / {r['windows'][-1]['rms_deg']:.4f} | {r['last_over_first']:.3f} | "
                     f"{r['later_over_second'][0]:.3f}-{r['later_over_second'][1]:.3f} | "
                     f"{r['memory'][0]['rss_mb']:.0f} / {r['memory'][-2]['rss_mb']:.0f} | "
                     f"{r['rss_growth_run_mb']:.1f} / {r['expected_rss_growth_run_mb']:.1f} | "
                     f"{'yes' if r['ok'] else 'NO'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0, help="simulated hours per controller")
    ap.add_argument("--controller", action="append", choices=tuple(CONTROLLERS),
                    help="repeatable; default: every controller")
    ap.add_argument("--window-min", type=float, default=10.0, help="statistics window [min]")
    ap.add_argument("--tracemalloc", action="store_true", help="also trace Python allocations (slower)")
    ap.add_argument("--json", help="write the full results here")
    args = ap.parse_args(argv)
    if not (args.hours > 0 and args.window_min > 0 and args.window_min * 60 <= args.hours * 3600):
        ap.error("--hours and --window-min must be positive, the window no longer than the run")
    results = []
    for c in args.controller or list(CONTROLLERS):
        # a fresh process per controller: its memory figures are its own, not the allocator's leftovers
        with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            r = pool.submit(soak, c, args.hours, args.window_min, args.tracemalloc).result()
        results.append(r)
        w = r.get("windows", [])
        print(f"{c}: {r.get('status', r['error'])} in {r['wall_s']:.1f} s; RMS per window [deg] "
              + " ".join(f"{x['rms_deg']:.4f}" for x in w)
              + f"; RSS {r['rss_start_mb']:.0f} -> {r['memory'][-1]['rss_mb']:.0f} MB"
              + (f"; traced peak {r['tracemalloc_peak_mb']:.1f} MB (expected arrays "
                 f"{r['expected_preallocated_mb']:.1f} MB), traced growth over the run "
                 f"{r.get('traced_growth_mb', 0):.3f} MB" if args.tracemalloc else ""), flush=True)
    print()
    print(table(results))
    if args.json:
        outputs.write_json(args.json, results)
    return 0 if all(r.get("ok") for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
