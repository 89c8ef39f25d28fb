"""SIGINT/SIGTERM as a request to stop a run cleanly (an entry-point module: the CLI and
the benchmarks create the one StopRequest they use; nothing here is module state).

The first signal only sets a flag that the simulation loop asks every tick
(`loop.simulate(..., should_stop=stop)`); the run then ends as "interrupted", its partial
outputs are written (atomically, marked incomplete) and the process exits with 128 +
the signal number (130 for SIGINT, 143 for SIGTERM).  A second signal while that is
going on restores the default action and re-delivers itself: the process dies at once,
leaving at most temporary `.NAME.*.part` files, never a file under a final name.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Callable flag: True once SIGINT or SIGTERM arrived while `installed()` was active.

    Args:
        announce: a line written to stderr the first time the flag is asked, i.e. when the
            loop's first tick runs (tells a user, or a test, that the simulation started).
    """

    def __init__(self, announce: str | None = None) -> None:
        self.signum: int | None = None
        self._announce = announce

    def __call__(self) -> bool:
        if self._announce is not None:
            sys.stderr.write(self._announce + "\n")
            sys.stderr.flush()
            self._announce = None
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        """128 + the signal number (the shell's convention), 0 when no signal came."""
        return 0 if self.signum is None else 128 + int(self.signum)

    @property
    def name(self) -> str:
        return "" if self.signum is None else signal.Signals(self.signum).name

    def _handle(self, signum: int, frame) -> None:  # noqa: ARG002
        if self.signum is not None:  # second signal: stop now
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        self.signum = signum

    @contextlib.contextmanager
    def installed(self) -> Iterator[StopRequest]:
        """Handle SIGINT and SIGTERM inside the block (main thread only; elsewhere a no-op),
        restoring the previous handlers afterwards."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = {s: signal.signal(s, self._handle) for s in SIGNALS}
        try:
            yield self
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
