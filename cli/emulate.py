"""`quad3dof emulate DIR --pty`: an export's PIL firmware on simavr, its UART0 on a pty, until stopped."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from quad3dof.cli.common import EXIT_FAILED, EXIT_OK
from quad3dof.cli.interrupt import StopRequest
from quad3dof.core.errors import RunFailure
from quad3dof.embedded import emulate as emulation

POLL_S = 0.1  # how often the emulator is checked on [s]


def emulate(args) -> int:
    """Print the pty's path (stdout, one line) and keep the emulator up until SIGINT or SIGTERM."""
    elf = emulation.firmware(Path(args.folder))
    stop = StopRequest()
    with stop.installed(), emulation.PtyEmulator(elf) as emu:
        print(emu.path, flush=True)
        sys.stderr.write(f"quad3dof: emulate: {elf} on simavr (atmega2560, 16 MHz), UART0 on {emu.path}; "
                         f"`quad3dof run SCENARIO --impl hil --port {emu.path}` talks to it; Ctrl-C stops it\n")
        while not stop() and emu.exit_code() is None:
            time.sleep(POLL_S)
        code = emu.exit_code()
        if code is not None and stop.signum is None:
            raise RunFailure("emulate", f"the emulator stopped (exit {code}); it said: {emu.said()}")
    sys.stderr.write(f"quad3dof: emulate: stopped by {stop.name}\n")
    return EXIT_OK if stop.signum is not None else EXIT_FAILED
