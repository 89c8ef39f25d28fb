"""`quad3dof gains` and `quad3dof model`: what a design and a variant's linear model are."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from quad3dof.cli.common import EXIT_OK
from quad3dof.control import designs
from quad3dof.twin import linear, model
from quad3dof.core.errors import InputError
from quad3dof.twin.gamma import TABLE10


def gains(args) -> int:
    """Print (or --json) a controller design."""
    rig = model.build(args.variant, path=args.model_path)  # (the rate was checked up front by the CLI)
    weights = None
    if args.gains:
        from quad3dof.tuning import tune

        controller, weights = tune.load_gains(args.gains)
        if controller != args.controller:
            raise InputError("--gains", f"a gains file for --controller {args.controller}", controller)
    if args.gammas in ("model", "paper"):
        gammas = args.gammas
    else:
        from quad3dof.identification import rigfile  # a rig file's Gamma (the identification's modules)

        gammas = rigfile.design_model(args.gammas)
    d = designs.design(args.controller, rig, args.rate, preset=args.preset, gammas=gammas, r_d=args.rd,
                        units=args.units, weights=weights)
    rep = dict(d.report)
    for axis, m in designs.margins(d).items():
        rep[axis] = {**rep[axis], **dataclasses.asdict(m)}
    if args.json:
        print(json.dumps(rep, indent=2, sort_keys=True))
        return EXIT_OK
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


def model_info(args) -> int:
    """Print (or --json) the variant's inertia, Gamma and linear model."""
    rig = model.build(args.variant, path=args.model_path)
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
