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


class StageProgress:
    """Callable progress(stage, evaluations, best_cost) for an identification: a line on stderr at
    each new stage and at least every `every_s` seconds, on a terminal or not.

    Args:
        what: the command ("identify").
        stream: where to write (stderr).
        every_s: the longest silence [s].
    """

    def __init__(self, what: str, stream: TextIO | None = None, every_s: float = LINE_EVERY_S) -> None:
        self.what = what
        self.stream = stream if stream is not None else sys.stderr
        self.every_s = every_s
        self._t0 = time.monotonic()
        self._last = -float("inf")
        self._stage = ""

    def __call__(self, stage: str, evaluations: int, best_cost: float) -> None:
        now = time.monotonic()
        if stage == self._stage and now - self._last < self.every_s:
            return
        self._stage, self._last = stage, now
        cost = f", best cost {best_cost:.5g}" if best_cost == best_cost else ""
        self.stream.write(f"quad3dof: {self.what}: {stage}, {evaluations} evaluations{cost} "
                          f"({now - self._t0:.0f} s)\n")
        self.stream.flush()
