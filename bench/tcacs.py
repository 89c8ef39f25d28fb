"""TCACS against scipy's differential_evolution on the TCACS paper's test functions.

    python bench/tcacs.py [--runs 20] [--budget 10000]

For each function: success rate (|f - f*| < 1e-4 |f*| + 1e-4) and mean evaluations of
TCACS (tol 1e-6) and of differential_evolution (same evaluation budget, polish off, same
seeds).  CMA-ES is not compared: no CMA-ES package is among the project's dependencies.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.optimize import differential_evolution

from quad3dof.tuning import tcacs
from quad3dof.tuning import testfunctions as tf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--budget", type=int, default=10000)
    args = ap.parse_args()
    print(f"{'function':16s} {'TCACS ok':>9s} {'evals':>7s} {'DE ok':>7s} {'evals':>7s}")
    for name, (f, bounds, f_star) in tf.FUNCTIONS.items():
        t_ok, t_ev, d_ok, d_ev = 0, [], 0, []
        n = len(bounds)
        popsize = 15
        maxiter = max(1, args.budget // (popsize * n) - 1)
        for s in range(args.runs):
            r = tcacs.minimize(f, bounds, seed=s, max_nfev=args.budget, tol=1e-6)
            t_ok += tf.success(r.fun, f_star)
            t_ev.append(r.nfev)
            d = differential_evolution(f, bounds, seed=s, maxiter=maxiter, popsize=popsize, tol=1e-8, polish=False)
            d_ok += tf.success(d.fun, f_star)
            d_ev.append(d.nfev)
        print(f"{name:16s} {t_ok:4d}/{args.runs:<4d} {np.mean(t_ev):7.0f} {d_ok:3d}/{args.runs:<3d} {np.mean(d_ev):7.0f}")


if __name__ == "__main__":
    main()
