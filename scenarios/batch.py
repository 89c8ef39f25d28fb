"""Many independent runs in processes, results in order, stoppable between runs: the engine
of the comparison and of the fault matrix."""

from __future__ import annotations

import concurrent.futures
import signal
from collections.abc import Callable, Sequence


def ignore_sigint() -> None:
    """Workers leave SIGINT (Ctrl-C reaches the whole process group) to the parent, which
    decides what stops."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_all(fn: Callable, items: Sequence, jobs: int = 1, progress=None, should_stop=None) -> list:
    """fn(item) for every item, in `jobs` processes; results in item order whatever the job count.

    Args:
        fn: a picklable function of one item.
        items: the work.
        jobs: processes (1: in this process).
        progress: progress(done, total) after each finished item.
        should_stop: asked between items; once it answers True no item starts, the running
            ones finish, and the results of the finished items come back (in item order,
            fewer than len(items)).
    """
    stop = should_stop or (lambda: False)
    if jobs <= 1:
        out = []
        for i, item in enumerate(items):
            if stop():
                break
            out.append(fn(item))
            if progress:
                progress(i + 1, len(items))
        return out
    with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, initializer=ignore_sigint) as pool:
        futures = [pool.submit(fn, item) for item in items]
        pending, done = set(futures), 0
        while pending:
            finished, pending = concurrent.futures.wait(pending, timeout=0.2,
                                                        return_when=concurrent.futures.FIRST_COMPLETED)
            done += len(finished)
            if finished and progress:
                progress(done, len(items))
            if pending and stop():
                for f in pending:
                    f.cancel()
                concurrent.futures.wait(pending)
                break
        return [f.result() for f in futures if f.done() and not f.cancelled()]
