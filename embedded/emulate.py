"""An export folder's PIL firmware on simavr behind a pseudo-terminal: a board without the board.

The harness's pty mode (`harness pty ELF`) opens the pty, prints its path and moves bytes between
it and the chip's UART0; `run --impl hil --port PATH` then talks to it as to a board on a serial
port.  The emulator stops with its parent (the harness asks the kernel for SIGTERM when its parent
exits) and on `close`.
"""

from __future__ import annotations

import json
import select
import subprocess
import tempfile
from pathlib import Path

from quad3dof.core.errors import InputError, RunFailure
from quad3dof.embedded import package, pil

START_S = 10.0  # the longest wait for the pty's path [s]
PIL_ELF = "quad3dof_pil.elf"


def firmware(folder: Path) -> Path:
    """The PIL firmware of an atmega2560 export folder (InputError "folder" otherwise)."""
    expected = f"an export folder for atmega2560 with its {PIL_ELF} (quad3dof export --target atmega2560 --out DIR)"
    manifest = folder / package.MANIFEST
    if not folder.is_dir():
        raise InputError("folder", expected, f"{folder}: no such folder")
    if not manifest.is_file():
        raise InputError("folder", expected, f"{folder}: no {package.MANIFEST}")
    try:
        target = json.loads(manifest.read_text(encoding="utf-8")).get("target")
    except (ValueError, AttributeError):
        raise InputError("folder", expected, f"{manifest}: not an export manifest") from None
    if target != "atmega2560":
        raise InputError("folder", expected, f"{manifest}: target {target!r}")
    elf = folder / PIL_ELF
    if not elf.is_file():
        raise InputError("folder", expected, f"{folder}: no {PIL_ELF} (run make in it)")
    return elf


class PtyEmulator:
    """The firmware on simavr with UART0 on a new pty.

    Args:
        elf: the PIL firmware.

    Attributes:
        path: the pty's device path (e.g. /dev/pts/3).
    """

    def __init__(self, elf: Path) -> None:
        exe = pil.harness()
        self._log = tempfile.TemporaryFile()
        self._proc = subprocess.Popen([str(exe), "pty", str(elf)], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=self._log)
        assert self._proc.stdout is not None
        ready, _, _ = select.select([self._proc.stdout], [], [], START_S)
        line = self._proc.stdout.readline().decode(errors="replace").strip() if ready else ""
        if not line.startswith("/"):
            said = self.said()
            self.close()
            raise RunFailure("emulate", f"the emulator gave no pty within {START_S:g} s (it said: {said})")
        self.path = line

    def said(self) -> str:
        """The last of what the emulator wrote on stderr, or 'nothing'."""
        self._log.seek(0)
        return self._log.read().decode(errors="replace").strip()[-400:] or "nothing"

    def exit_code(self) -> int | None:
        """None while it runs, else its exit status."""
        return self._proc.poll()

    def close(self) -> None:
        """SIGTERM, then SIGKILL after pil.STOP_S; waits for it."""
        pil.stop_child(self._proc, self._log, self._proc.terminate)

    def __enter__(self) -> PtyEmulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
