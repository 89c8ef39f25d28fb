"""`quad3dof export`: a designed controller as C for the board (embedded.package)."""

from __future__ import annotations

from pathlib import Path

from quad3dof.cli.common import EXIT_OK
from quad3dof.control import designs
from quad3dof.embedded import chain as chainlib, package
from quad3dof.tuning import tune
from quad3dof.twin import calibration, model
from quad3dof.core.errors import InputError
from quad3dof.twin.mixer import Mixer


def design_for(args, controller: str | None = None):
    """(design, rig, source lines) of --controller / --gains / --preset / --params / --variant / --rate."""
    controller = controller or args.controller
    weights, preset = None, args.preset
    source = [f"controller {controller}, preset {preset}, variant {args.variant}, {args.rate:g} Hz"]
    if args.gains:
        name, weights = tune.load_gains(args.gains)
        if name != controller:
            raise InputError("--gains", f"a gains file for --controller {controller}", name)
        source.append(f"gains file {args.gains} (tuned weights replace the preset's)")
    cal = None
    if args.params:  # every file identify writes is a rig file ([rig], with its [gamma])
        cal = calibration.load(args.params)
        source.append(f"identified rig {args.params} (its terms and mixer constants)")
    rig = model.build(args.variant, path=args.model_path, parameters=cal)
    d = designs.design(controller, rig, args.rate, preset=preset, weights=weights)
    return d, rig, tuple(source)


def export(args) -> int:
    """Write the export folder (C, sketch, Makefile) and check that it builds."""
    out = Path(args.out)
    package.check_folder(out)  # before any design work
    d, rig, source = design_for(args)
    ch = chainlib.from_design(args.controller, d.controller, Mixer(rig.rotors), 1.0 / args.rate, source)
    ex = package.write(ch, out, args.target)
    size = "" if ex.flash_bytes is None else f"; firmware {ex.flash_bytes} B flash, {ex.ram_bytes} B RAM"
    print(f"export: {args.controller} ({ch.kind}) at {args.rate:g} Hz for {args.target}{size}; "
          f"{len(ex.files)} files -> {out}/")
    return EXIT_OK
