"""Progress of long commands on stderr: a bar on a terminal, otherwise a plain line at
least every `every_s` seconds (and at the end), so that a log file or CI shows the work
going on."""

from __future__ import annotations

import sys
import time
from typing import TextIO

BAR_WIDTH = 30  # [characters]
LINE_EVERY_S = 10.0  # [s] between progress lines when stderr is not a terminal


class Progress:
    """Callable progress(done, total, note="") for batches and searches.

    Args:
        unit: what is counted ("runs", "cells", "iterations").
        stream: where to write (stderr).
        every_s: seconds between lines when the stream is not a terminal.
    """

    def __init__(self, unit: str, stream: TextIO | None = None, every_s: float = LINE_EVERY_S) -> None:
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.every_s = every_s
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = time.monotonic()
        self._open = False

    def __call__(self, done: int, total: int, note: str = "") -> None:
        text = f"{done}/{total} {self.unit}" + (f"  {note}" if note else "")
        if self.tty:
            fill = int(BAR_WIDTH * done / max(1, total))
            self.stream.write(f"\r[{'#' * fill}{'.' * (BAR_WIDTH - fill)}] {text}   ")
            self._open = done < total
            if done >= total:
                self.stream.write("\n")
        else:
            now = time.monotonic()
            if now - self._last < self.every_s and done < total:
                return
            self._last = now
            self.stream.write(f"quad3dof: {text}\n")
        self.stream.flush()

    def close(self) -> None:
        """End an unfinished bar's line (before other output)."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
