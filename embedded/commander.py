"""The exported chain in the loop: a designed controller as a SIL or PIL commander.

The loop (twin.loop.simulate) and the runner (scenarios.runner.run_scenario) are the ones
every run uses; `scenarios.runner.run_scenario(commander=...)` takes a function of the design
and the mixer, and `factory` makes one that exports the design and runs its C.
"""

from __future__ import annotations

from collections.abc import Callable

from quad3dof.control.designs import Design
from quad3dof.embedded import chain as chainlib, pil, toolchain
from quad3dof.embedded.fil import FilCommander
from quad3dof.embedded.hil import DEFAULT_BAUD, HilCommander
from quad3dof.embedded.pil import PilCommander
from quad3dof.embedded.sil import SilCommander
from quad3dof.core.errors import InputError
from quad3dof.twin.mixer import Mixer

IMPLS = ("python", "sil", "pil", "fil", "hil")
Commanders = SilCommander | PilCommander | FilCommander | HilCommander


def require_tools(impl: str) -> None:
    """Look up what `impl` compiles with (the host compiler; for pil avr-gcc and the simavr
    harness, built once), so that a missing tool is named before anything is simulated.

    Raises:
        toolchain.MissingTool: the tool and the package that brings it.
    """
    if impl == "hil":  # the board computes; the probe step's reference is numpy
        return
    toolchain.host_compiler()
    if impl in ("pil", "fil"):
        toolchain.avr()
        pil.harness()
    if impl == "fil":
        toolchain.arduino_core()


def make(impl: str, design: Design, mixer: Mixer, source: tuple[str, ...] = (), port: str | None = None,
         baud: int = DEFAULT_BAUD) -> Commanders:
    """The design's exported chain on the mixer, as `compiled` runs it."""
    rate = float(design.report["rate_hz"])
    return compiled(impl, chainlib.from_design(str(design.report["controller"]), design.controller, mixer, 1.0 / rate,
                                               source), port, baud)


def compiled(impl: str, ch: chainlib.Chain, port: str | None = None, baud: int = DEFAULT_BAUD) -> Commanders:
    """An exported chain compiled for the host (sil), run on simavr (pil), its sketch built with the
    Arduino core and run on simavr (fil), or on a board at `port` running its PIL firmware (hil)."""
    if impl == "sil":
        return SilCommander(ch)
    if impl == "pil":
        return PilCommander(ch)
    if impl == "fil":
        return FilCommander(ch)
    if impl == "hil":
        if port is None:
            raise InputError("port", "the board's serial port for hil", "none")
        return HilCommander(ch, port, baud)
    raise InputError("impl", "sil, pil, fil or hil (python runs the Python controller)", impl)


def factory(impl: str, made: list, source: tuple[str, ...] = (), port: str | None = None,
            baud: int = DEFAULT_BAUD) -> Callable[[Design, Mixer], object]:
    """A runner hook that makes the commander and appends it to `made` (for its figures)."""
    def build(design: Design, mixer: Mixer):
        cmd = make(impl, design, mixer, source, port, baud)
        made.append(cmd)
        return cmd
    return build
