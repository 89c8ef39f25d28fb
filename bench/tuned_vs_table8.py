"""Tuned weights against Table 8 on the MuJoCo twin: the README's table.

    python bench/tuned_vs_table8.py GAINS.toml [--scenario S ...] [--rate HZ]

Runs each scenario (full length) with the weights of a `quad3dof tune` gains file, with the
paper's Table 8 (`paper` preset, continuous gains run sampled) and with the `twin` preset,
all on the twin at the same rate, and prints a markdown table: per scenario the ITSE of
eq. (28) plus the tuner's saturation penalty, the RMSE of roll and pitch, whether the
sampled loop is stable (spectral radius of the running gains), and the run's status.
"""

from __future__ import annotations

import argparse

import quad3dof  # noqa: F401  first: one BLAS thread, as the CLI runs
from quad3dof.tuning import tune
from quad3dof.scenarios import loader, runner


def _row(res) -> str:
    m = res.summary.metrics
    cost = m.itse + tune.SATURATION_PENALTY * m.saturation_depth_s
    radius = max(d.get("spectral_radius_running", d.get("spectral_radius", float("nan")))
                 for d in res.summary.design.values() if isinstance(d, dict))
    r = m.rmse_deg
    return f"{cost:.4g} / {r['roll']:.2f}, {r['pitch']:.2f} deg / {radius:.6f} ({res.status})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gains")
    ap.add_argument("--scenario", action="append")
    ap.add_argument("--rate", type=float, default=50.0)
    args = ap.parse_args()
    controller, weights = tune.load_gains(args.gains)
    scenarios = args.scenario or ["regulation", "tracking", "disturbance"]
    sets = [(f"tuned ({args.gains})", dict(weights=weights)), ("Table 8 (`paper`)", dict(preset="paper")),
            ("`twin` preset", dict(preset="twin"))]
    print("| weights | " + " | ".join(f"{s}: cost / RMSE roll, pitch / spectral radius" for s in scenarios) + " | total cost |")
    print("|---" * (len(scenarios) + 2) + "|")
    for label, kw in sets:
        cells, total = [], 0.0
        for s in scenarios:
            res = runner.run_scenario(loader.find(s), controller=controller, plan_changes={"rate_hz": args.rate,
                                      "record_poses": False}, warn=None, **kw)
            m = res.summary.metrics
            total += m.itse + tune.SATURATION_PENALTY * m.saturation_depth_s
            cells.append(_row(res))
        print(f"| {label} | " + " | ".join(cells) + f" | {total:.4g} |")


if __name__ == "__main__":
    main()
