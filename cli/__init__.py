"""`quad3dof`: the command line.

The parser is built from light tables only (the controller registry, the variants, the
shipped scenario names, the identification terms), so that `--help`, `list`, `--version`
and the refusal of a bad name, number or missing file answer at once; a command's module
(one per command family: `run`, `design`, `identify`, `tune`, `faults`, `export`, `catalog`) is
imported when that command runs, and only it imports the simulation.

Exit status: 0 success (run: pass criteria hold), 1 run failed its criteria or diverged, 2 bad
input (one line on stderr naming the option or field and what was expected).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path

from quad3dof import __version__, scenarios
from quad3dof.cli.common import (EXIT_BAD_INPUT, EXIT_FAILED, Parser, as_option, existing_file, finite_float,
                                 integer, seed)
from quad3dof.control import registry
from quad3dof.twin import faultkinds, variants
from quad3dof.core.errors import InputError, RunFailure

#: library fields set by options common to several commands
COMMON_FIELDS = {"rate_hz": "--rate", "duration_s": "--duration", "controller": "--controller", "preset": "--preset",
                 "units": "--units", "gammas": "--gammas", "r_d": "--rd", "variant": "--variant", "free": "--free",
                 "seed": "--seed", "jobs": "--jobs", "scheduler": "--scheduler", "samples": "--samples"}
#: where the rerun viewer listens by default (`rerun --serve-web` or the native viewer)
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"


def _scenario(text: str) -> str:
    """A shipped scenario or comparison name, or an existing .toml path."""
    if text in scenarios.names() or Path(text).is_file():
        return text
    if text.endswith(".toml"):
        raise argparse.ArgumentTypeError(f"scenario: expected an existing scenario file, found {text!r} (no such file)")
    raise argparse.ArgumentTypeError(f"scenario: expected a scenario file or one of {', '.join(scenarios.names())}, "
                                     f"found {text!r}")


def _named_or_file(option: str, names: tuple[str, ...], what: str):
    def conv(text: str) -> str:
        if text in names or Path(text).is_file():
            return text
        raise argparse.ArgumentTypeError(f"{option}: expected {' or '.join(names)} or {what}, found {text!r}"
                                         + ("" if Path(text).suffix == "" else " (no such file)"))
    return conv


def _scheduler(text: str) -> str:
    """A Dask scheduler address (tcp://HOST:PORT, HOST:PORT) or local:N (N >= 1 workers)."""
    if text.startswith("local:"):
        n = text.partition(":")[2]
        if n.isdigit() and int(n) >= 1:
            return text
    elif ":" in text and not text.endswith(":"):
        return text
    raise argparse.ArgumentTypeError(f"--scheduler: expected a Dask scheduler address (tcp://HOST:PORT) or local:N "
                                     f"(N >= 1 workers started here), found {text!r}")


def _scheduler_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--scheduler", type=_scheduler, metavar="ADDRESS|local:N",
                   help=f"run the {what} on a Dask cluster: a running scheduler (tcp://HOST:PORT) or local:N (N "
                        "workers started and stopped here); the same bytes as --jobs 1 (pip install "
                        "'quad3dof[dask]'; docs/cluster.md)")


def _model_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", dest="model_path", default=str(variants.MODEL_PATH),
                   type=existing_file("--model", "an MJCF file"),
                   help="the base MJCF model (default: the shipped models/quad3dof.xml)")


def _add_run(sub) -> None:
    r = sub.add_parser("run", help="run a scenario (or a comparison) headless; writes NAME.rrd, NAME.csv, NAME.json",
                       description="Run a shipped scenario or comparison, or a scenario .toml file, on the twin.")
    r.add_argument("scenario", type=_scenario, help=f"one of {', '.join(scenarios.names())}, or a .toml path")
    r.add_argument("--controller", choices=registry.NAMES, help="controller (default: the scenario's)")
    r.add_argument("--preset", choices=registry.PRESETS, default="twin", help="weights: tuned on the twin, or the "
                   "paper's as printed")
    r.add_argument("--units", choices=registry.INPUT_UNITS, default="acceleration",
                   help="read the preset's weights as acceleration (the authors' code) or torque weights")
    r.add_argument("--gammas", default="model", type=_named_or_file("--gammas", registry.GAMMA_SOURCES, "a FIT.toml"),
                   help="design model: model (the variant's Gamma), paper (Table 10) or an identified FIT.toml")
    r.add_argument("--variant", choices=variants.NAMES, help="rig variant (default: the scenario's)")
    r.add_argument("--rate", type=finite_float("--rate", 0.0), help="controller rate [Hz], must divide the physics "
                   "rate (default: the scenario's, 50 Hz for the shipped ones)")
    r.add_argument("--duration", type=finite_float("--duration", 0.0), help="simulated time [s] (default: the "
                   "scenario's)")
    r.add_argument("--seed", type=seed, help="seed of the AHRS noise (default: the scenario's)")
    r.add_argument("--out", help="output folder, its NAME.* replaced (default: runs/NAME/; runs/NAME-IMPL/ with "
                   "--impl sil|pil|fil|hil)")
    r.add_argument("--no-record", action="store_true", help="skip the .rrd recording")
    r.add_argument("--connect", nargs="?", const=DEFAULT_CONNECT_URL, metavar="URL",
                   help="also stream the run to a running Rerun viewer while it goes (default URL: "
                        f"{DEFAULT_CONNECT_URL}); exit 2 before simulating if none answers there")
    r.add_argument("--jobs", type=integer("--jobs", 1), default=1, help="processes for a comparison")
    _scheduler_option(r, "comparison's runs")
    r.add_argument("--samples", type=integer("--samples", 1), metavar="N",
                   help="a comparison's Monte Carlo samples per controller and scenario (default: the file's)")
    r.add_argument("--gains", type=existing_file("--gains", "a gains file from quad3dof tune"),
                   help="a gains file from quad3dof tune (sets the controller)")
    r.add_argument("--params", type=existing_file("--params", "an identified rig file"), metavar="RIG.toml",
                   help="run on the rig identified in this file (quad3dof identify --out RIG.toml): its thrust "
                        "curve, CG, friction on the variant")
    r.add_argument("--impl", choices=("python", "sil", "pil", "fil", "hil"), default="python",
                   help="the controller that runs: the Python one, its exported C compiled for this machine (sil), "
                        "for the ATmega2560 on simavr at 16 MHz (pil), the exported Arduino sketch on simavr with "
                        "the UM7 on its serial port and the ESCs on its PWM (fil), or a board on --port running the "
                        "PIL firmware (hil)")
    r.add_argument("--port", metavar="DEV", help="the board's serial port, required with --impl hil (e.g. "
                   "/dev/ttyACM0, or the pty `quad3dof emulate DIR --pty` prints)")
    r.add_argument("--baud", type=integer("--baud", 1), help="the serial port's rate for --impl hil [bit/s] (default: "
                   "1000000, the PIL firmware's UART0)")
    _model_option(r)
    r.set_defaults(command_module="run", command="run", fields={"port": "--port"})
    rp = sub.add_parser("replay", help="drive the twin open loop with a log's rotor commands",
                        description="Replay a CSV rig log's rotor commands on the twin from the log's first row.")
    rp.add_argument("log", type=existing_file("LOG", "a CSV rig log"), help="a CSV rig log (conventions.md schema)")
    rp.add_argument("--variant", choices=variants.NAMES, default="nominal", help="rig variant")
    rp.add_argument("--free", help="free axes, e.g. roll,pitch (default: the variant's)")
    rp.add_argument("--out", help="output folder (default: runs/LOGNAME/)")
    rp.add_argument("--no-record", action="store_true", help="skip the .rrd recording")
    _model_option(rp)
    rp.set_defaults(command_module="run", command="replay", fields={})


def _add_design(sub) -> None:
    g = sub.add_parser("gains", help="print a controller design: gains, poles, spectral radius, margins")
    g.add_argument("--controller", required=True, choices=registry.NAMES, help="controller")
    g.add_argument("--preset", choices=registry.PRESETS, default="twin", help="weights preset")
    g.add_argument("--gammas", default="model", type=_named_or_file("--gammas", registry.GAMMA_SOURCES, "a FIT.toml"),
                   help="design model: model, paper (Table 10) or an identified FIT.toml")
    g.add_argument("--variant", choices=variants.NAMES, default="nominal", help="rig variant the design is for")
    g.add_argument("--rate", type=finite_float("--rate", 0.0), default=50.0, help="controller rate [Hz]")
    g.add_argument("--rd", type=finite_float("--rd"), help="R_d of the game (lqir-dg, lqir-dg-mimo; default: the "
                   "preset's)")
    g.add_argument("--units", choices=registry.INPUT_UNITS, default="acceleration",
                   help="read the weights as acceleration (the authors' code) or torque weights")
    g.add_argument("--gains", type=existing_file("--gains", "a gains file from quad3dof tune"),
                   help="a gains file from quad3dof tune")
    g.add_argument("--json", action="store_true", help="print the design report as JSON")
    _model_option(g)
    g.set_defaults(command_module="design", command="gains", fields={})
    mo = sub.add_parser("model", help="inertia, Gamma, A and B of a variant (analytic against linearized)")
    mo.add_argument("--variant", choices=variants.NAMES, default="nominal", help="rig variant")
    mo.add_argument("--json", action="store_true", help="print as JSON")
    _model_option(mo)
    mo.set_defaults(command_module="design", command="model_info", fields={})


def _log_selection(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="*", metavar="LOG", type=existing_file("LOG", "a log file"),
                   help="CSV rig logs (all axes free), or .mat files described in --manifest")
    p.add_argument("--manifest", type=existing_file("--manifest", "a manifest TOML"),
                   help="a manifest of [[log]] descriptions (e.g. ../shared/rig-data/manifest.toml)")
    p.add_argument("--kind", choices=("open-loop", "closed-loop"),
                   help="select manifest entries by kind (default: all)")
    p.add_argument("--match", help="select manifest entries whose file matches this glob (default: all)")


def _add_identify(sub) -> None:
    idp = sub.add_parser("identify", help="identify the twin from open-loop logs (its MJCF terms replayed by MuJoCo "
                         "itself, from generic priors); writes a rig file",
                         description="Identify the twin's terms (inertia, rotor curves, lag, CG, friction) from the "
                         "open-loop logs' windows: a regression on MuJoCo's inverse dynamics over a grid of thrust "
                         "exponents and lags, then MuJoCo replays refined by least squares (docs/identification.md).")
    _log_selection(idp)
    idp.add_argument("--method", choices=("twin", "gamma"), default="twin",
                     help="twin: the MJCF's own terms on MuJoCo; gamma: the paper's reduced Gamma model by NLS-TRR, "
                          "written as the twin it describes")
    idp.add_argument("--validate", default="*OpenLoop/3DOF/*", metavar="GLOB",
                     help="logs whose file matches are held out and scored only ('none': fit them all)")
    idp.add_argument("--starts", type=integer("--starts", 1), default=4,
                     help="points of the regression that start the MuJoCo fit: its best, then the best of each band "
                          "of thrust exponents")
    idp.add_argument("--report", metavar="FILE.html",
                     help="also write an HTML report (fit per family, terms, every window's replay)")
    idp.add_argument("--out", help="write the rig file (TOML) here (default: print only)")
    idp.add_argument("--json", action="store_true", help="print the rig file's content as JSON")
    idp.set_defaults(command_module="identify", command="identify",
                     fields={"method": "--method", "starts": "--starts", "train": "LOG or --manifest"})
    cp = sub.add_parser("compare", help="replay logs on the identified twin and score the match",
                        description="Replay open-loop logs' windows and re-run closed-loop logs (from motors-on, "
                        "through the rig's own chain) on the twin of a rig file.")
    _log_selection(cp)
    cp.add_argument("--params", type=existing_file("--params", "a rig file from quad3dof identify"),
                    metavar="RIG.toml", help="the identified rig (default: the shipped models/rig.toml)")
    cp.add_argument("--out", help="output folder for compare.json, compare.rrd and png/ (default: print only)")
    cp.add_argument("--no-record", action="store_true", help="skip the .rrd recording")
    cp.add_argument("--json", action="store_true", help="print the result as JSON")
    cp.add_argument("--impl", choices=("python", "sil", "pil"), default="python",
                    help="the closed-loop logs' chain: the Python rig chain, or that chain exported as C compiled for "
                         "this machine (sil) or for the ATmega2560 on simavr at 16 MHz (pil)")
    cp.add_argument("--closed-loop-bands", action="store_true",
                    help="also give each closed-loop re-run a 90 %% band: the rig file's posterior's 32 twins, each "
                         "re-run through the Python rig chain (32x the closed-loop time)")
    cp.set_defaults(command_module="identify", command="compare", fields={})
    cv = sub.add_parser("convert", help="write a described .mat log in the CSV rig-log schema")
    cv.add_argument("log", nargs="?", type=existing_file("LOG", "a .mat log"), help="the .mat file")
    cv.add_argument("--describe", type=existing_file("--describe", "a manifest TOML"),
                    help="the manifest that describes it (default: the nearest manifest.toml above the log)")
    cv.add_argument("--out", help="the CSV file (with --all: the folder, default runs/converted/)")
    cv.add_argument("--all", action="store_true", help="convert every described log that has rotor commands")
    cv.set_defaults(command_module="identify", command="convert", fields={})


def _add_tune(sub) -> None:
    tu = sub.add_parser("tune", help="tune a controller's weights with TCACS on the twin")
    tu.add_argument("--controller", required=True, choices=registry.TUNABLE, help="controller to tune")
    tu.add_argument("--scenario", action="append", type=_scenario,
                    help="scenario of the cost, repeatable (default: regulation)")
    tu.add_argument("--rate", type=finite_float("--rate", 0.0), default=50.0, help="controller rate [Hz]")
    tu.add_argument("--ants", type=integer("--ants", 2), default=15, help="ants per iteration")
    tu.add_argument("--iterations", type=integer("--iterations", 1), default=20, help="iterations of the search")
    tu.add_argument("--tol", type=finite_float("--tol", 0.0), default=1e-4,
                    help="stop when the ants' spread of cost falls below this")
    tu.add_argument("--seed", type=seed, default=0, help="seed of the search")
    tu.add_argument("--jobs", type=integer("--jobs", 1), default=1, help="processes that evaluate candidates")
    _scheduler_option(tu, "candidates of each iteration")
    tu.add_argument("--cost", choices=("itse", "itae"), default="itse",
                    help="itse (eq. 28) or itae (the authors' weighted ITAE), plus the saturation penalty")
    tu.add_argument("--duration", type=finite_float("--duration"),
                    help="override the scenarios' duration [s], one controller period to 3600 s")
    tu.add_argument("--out", help="the gains file (default: runs/tune/CONTROLLER_gains.toml)")
    tu.add_argument("--simulator", choices=("fast", "twin"), help="search on the compiled loop or on MuJoCo "
                    f"(default: fast for {', '.join(registry.FAST)} with itse, else twin)")
    tu.add_argument("--confirm", type=integer("--confirm", 0), default=8,
                    help="searched candidates re-run on MuJoCo besides the winner (fast model)")
    tu.add_argument("--no-record", action="store_true", help="do not write the .rrd next to the gains file")
    tu.set_defaults(command_module="tune", command="tune", fields={"tol": "--tol", "cost": "--cost",
                                                                    "model": "--simulator"})


def _add_faults(sub) -> None:
    fa = sub.add_parser("faults", help="the fault matrix: faults x severities x controllers; writes faults.csv, "
                        "faults.json, faults.md, faults.png",
                        description="Run the regulation scenario with one fault per cell (starting at 10 s) for each "
                        "controller, fault kind and severity.")
    fa.add_argument("--controller", action="append", choices=registry.NAMES,
                    help="controller, repeatable (default: lqir-dg, lqir, lqr, pid, adrc, dobc)")
    fa.add_argument("--fault", action="append", metavar="KIND", choices=faultkinds.KIND_NAMES,
                    help="a fault kind, repeatable (default: every kind; `quad3dof list` lists them with their "
                         "severity units)")
    fa.add_argument("--severity", action="append", help="low, medium or high, repeatable (default: all three); "
                    "with one --fault also a number in that kind's unit")
    fa.add_argument("--duration", type=finite_float("--duration", 0.0, high=3600.0), default=25.0,
                    help="run length [s] (faults start at 10 s)")
    fa.add_argument("--seed", type=seed, default=1, help="seed of the AHRS noise and of the random faults")
    fa.add_argument("--jobs", type=integer("--jobs", 1), default=1, help="processes")
    _scheduler_option(fa, "cells")
    fa.add_argument("--out", help="output folder (default: runs/fault-matrix/)")
    _model_option(fa)
    fa.set_defaults(command_module="faults", command="faults", fields={"fault": "--fault", "severity": "--severity"})


def _add_export(sub) -> None:
    ex = sub.add_parser("export", help="write a designed controller as C for the Arduino Mega2560 (or the host), "
                        "with an Arduino sketch and a Makefile", description="Export the whole command chain "
                        "(controller, mixer, ESC clip, rpm -> duty map) as portable C99 float code.")
    ex.add_argument("--controller", required=True, choices=registry.NAMES, help="controller")
    ex.add_argument("--preset", choices=registry.PRESETS, default="twin", help="weights preset")
    ex.add_argument("--gains", type=existing_file("--gains", "a gains file from quad3dof tune"),
                    help="a gains file from quad3dof tune")
    ex.add_argument("--params", type=existing_file("--params", "a RIG.toml from quad3dof identify"),
                    metavar="RIG.toml", help="design for an identified rig (its terms and mixer constants)")
    ex.add_argument("--variant", choices=variants.NAMES, default="nominal", help="rig variant the design is for")
    ex.add_argument("--rate", type=finite_float("--rate", 0.0), default=50.0, help="controller rate [Hz]")
    ex.add_argument("--target", required=True, choices=("atmega2560", "host"),
                    help="atmega2560: also build the firmware with avr-gcc; host: the shared library")
    ex.add_argument("--out", required=True, help="a new (or empty) folder, or an earlier export to replace")
    _model_option(ex)
    ex.set_defaults(command_module="export", command="export", fields={"out": "--out", "target": "--target",
                                                                       "params": "--params"})


def _add_emulate(sub) -> None:
    em = sub.add_parser("emulate", help="run an export folder's PIL firmware on simavr with its UART0 on a pty "
                        "(a board for run --impl hil)", description="Emulate the board: the export folder's "
                        "quad3dof_pil.elf on simavr's ATmega2560 at 16 MHz; prints the pty's path and runs until "
                        "SIGINT or SIGTERM.")
    em.add_argument("folder", metavar="DIR", help="an export folder (quad3dof export --target atmega2560 --out DIR)")
    em.add_argument("--pty", action="store_true", required=True,
                    help="put UART0 on a new pseudo-terminal and print its path (the one transport)")
    em.set_defaults(command_module="emulate", command="emulate", fields={"folder": "DIR"})


def build_parser() -> argparse.ArgumentParser:
    """The whole command line (light: no simulation imports)."""
    p = Parser(prog="quad3dof", description="MuJoCo digital twin of a 3-DoF gimballed quadrotor rig")
    p.add_argument("--version", action="version", version=f"quad3dof {__version__}")
    sub = p.add_subparsers(dest="subcommand", required=True, parser_class=Parser)
    _add_run(sub)
    _add_design(sub)
    _add_identify(sub)
    _add_tune(sub)
    _add_faults(sub)
    _add_export(sub)
    _add_emulate(sub)
    ls = sub.add_parser("list", help="scenarios, controllers, variants, fault kinds")
    ls.set_defaults(command_module="catalog", command="list_all", fields={})
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script and of `python -m quad3dof`."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a refused argument (2, one line already written)
        return int(exc.code or 0)
    fields = {**COMMON_FIELDS, **args.fields}
    try:
        if getattr(args, "rate", None) is not None:  # up front: a rate that cannot run is refused at once
            registry.check_rate(variants.timestep_s(getattr(args, "model_path", variants.MODEL_PATH)), args.rate)
        module = importlib.import_module(f"quad3dof.cli.{args.command_module}")
        return int(getattr(module, args.command)(args))
    except BrokenPipeError:  # the reader went away (`quad3dof list | head -1`): no traceback
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # what is still buffered goes nowhere at exit
        return EXIT_FAILED
    except InputError as exc:
        sys.stderr.write(f"quad3dof: error: {as_option(exc, fields)}\n")
        return EXIT_BAD_INPUT
    except RunFailure as exc:  # a part of the run failed while it ran (an exported chain's harness): one line
        sys.stderr.write(f"quad3dof: {args.command}: {exc}\n")
        return EXIT_FAILED
