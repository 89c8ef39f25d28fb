"""Where a batch's items run: processes on this machine (`LocalProcesses`, `--jobs N`) or the
workers of a Dask `distributed` cluster (`DaskExecutor`, `--scheduler ADDRESS` or `local:N`).

Both map one picklable function over the items and give the results back in item order, so a
batch's bytes never depend on where, or in which order, its items ran (every item carries its
own seed).  Dask is imported only when a `DaskExecutor` is made: `pip install 'quad3dof[dask]'`.

    with executors.open_executor(scheduler, jobs) as ex:
        rows = ex.map_ordered(fn, items, progress, should_stop)
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import importlib
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol, Self

from quad3dof import __version__
from quad3dof.core.errors import InputError

#: how long a command waits for a scheduler to answer at start, its handshake included [s]
CONNECT_TIMEOUT_S = 5.0
#: what a Dask scheduler's first message (its comm handshake, msgpack) carries, sent as it accepts
DASK_HANDSHAKE_KEY = b"pickle-protocol"
#: how long a command waits for a scheduler's first worker [s] (a cluster manager's workers start late)
WORKER_WAIT_S = 60.0
#: between looks at the cluster's finished items while none came in [s]
POLL_S = 0.02
#: how often an item whose result was lost with its worker is run again before the batch gives up
LOST_RETRIES = 3
#: at least this long between two counts of the busy workers (a scheduler round trip) [s]
BUSY_EVERY_S = 1.0
#: the software whose version a worker must share with this machine (its result bytes depend on them)
CHECKED = ("quad3dof", "mujoco", "numpy", "scipy")
INSTALL_HINT = "pip install 'quad3dof[dask]'"


def ignore_sigint() -> None:
    """Workers leave SIGINT (Ctrl-C reaches the whole process group) to the parent, which
    decides what stops."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class Lost(RuntimeError):
    """The cluster went away during a batch.

    Args:
        reason: what was lost (one line).
        results: the finished items' results, in item order (fewer than the items).
    """

    def __init__(self, reason: str, results: list) -> None:
        super().__init__(reason)
        self.reason = reason
        self.results = results


class Executor(Protocol):
    """Runs a batch; results in item order whatever runs them."""

    def map_ordered(self, fn: Callable, items: Sequence, progress=None, should_stop=None) -> list:
        """fn(item) for every item; results in item order.

        Args:
            fn: a picklable function of one item.
            items: the work.
            progress: progress(done, total[, note]) after finished items.
            should_stop: asked between items; once it answers True no item starts and the
                results of the finished items come back (in item order, fewer than the items).

        Raises:
            Lost: the cluster went away; its `results` are the finished items'.
        """
        ...

    @property
    def slots(self) -> int:
        """How many items can run at once."""
        ...

    def describe(self) -> str:
        """Where the items run, for a start line ("in 2 processes", "on 2 Dask workers at ...")."""
        ...


class _Closing:
    """A `with` block closes the executor (and whatever it started) also when the block fails."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalProcesses(_Closing):
    """`jobs` processes on this machine (1: in this process); the pool lives until `close()` and
    serves every batch in between (a search's iterations)."""

    def __init__(self, jobs: int = 1) -> None:
        if jobs < 1:
            raise InputError("jobs", "an integer >= 1", jobs)
        self.jobs = jobs
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None

    @property
    def slots(self) -> int:
        return self.jobs

    def describe(self) -> str:
        return f"in {self.jobs} process{'es' if self.jobs > 1 else ''}"

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def map_ordered(self, fn: Callable, items: Sequence, progress=None, should_stop=None) -> list:
        stop = should_stop or (lambda: False)
        if self.jobs <= 1:
            out = []
            for i, item in enumerate(items):
                if stop():
                    break
                out.append(fn(item))
                if progress:
                    progress(i + 1, len(items))
            return out
        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(max_workers=self.jobs, initializer=ignore_sigint)
        futures = [self._pool.submit(fn, item) for item in items]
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


def package_digest() -> str:
    """SHA-256 over the installed quad3dof package's files (its modules, models, scenarios and
    firmware sources, by relative path and bytes): two installs that share a version but not
    their code differ here."""
    import hashlib
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent  # the package root (the repository in an editable install)
    rooms = ("", "core", "twin", "control", "identification", "scenarios", "tuning", "cli", "cli/recording", "models",
             "embedded")
    digest = hashlib.sha256()
    for room in rooms:
        for f in sorted(p for p in (root / room).glob("*") if p.suffix in (".py", ".xml", ".toml", ".c", ".ino")
                        and p.is_file() and not (room == "" and p.name == "pyproject.toml")):
            digest.update(f"{room}/{f.name}\0".encode() + f.read_bytes() + b"\0")
    return digest.hexdigest()


def worker_versions() -> dict[str, str]:
    """The versions of `CHECKED` where this runs (on a worker: what its results are made with),
    and the digest of the quad3dof files it runs (`package_digest`)."""
    from importlib import metadata

    out = {"quad3dof": __version__, "quad3dof files": package_digest()}
    for dist in CHECKED[1:]:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def check_versions(here: dict[str, str], workers: dict[str, Any]) -> None:
    """Refuse workers whose software differs from this machine's (`worker_versions` on each).

    Raises:
        InputError: field "scheduler", naming the package, both versions and the worker.
    """
    for addr, theirs in sorted(workers.items()):
        if isinstance(theirs, BaseException):
            raise InputError("scheduler", f"workers that can import quad3dof {here['quad3dof']} (as here)",
                             f"{type(theirs).__name__}: {theirs} on {addr}")
        for name in CHECKED:
            if theirs.get(name) != here.get(name):
                raise InputError("scheduler", f"workers with {name} {here.get(name)} (as here)",
                                 f"{name} {theirs.get(name)} on {addr}")
        if theirs.get("quad3dof files") != here.get("quad3dof files"):
            raise InputError("scheduler", f"workers running the same quad3dof files as here (SHA-256 "
                             f"{here.get('quad3dof files', '')[:12]})",
                             f"{str(theirs.get('quad3dof files'))[:12]} on {addr} (an edited or other install "
                             f"of quad3dof {here['quad3dof']})")


def probe(address: str, deadline_s: float) -> float:
    """Refuse, within deadline_s, an address where no Dask scheduler answers: nothing listens, it
    does not accept, or what accepts sends no Dask handshake (a web server, say) - the cases in
    which distributed's own connect retries for longer than its timeout or waits forever.

    Returns:
        What is left of the deadline [s] (at least 0.1 s), for distributed's own connect.

    Raises:
        InputError: field "scheduler", naming the address, the deadline and what happened.
    """
    import socket
    import urllib.parse

    parts = urllib.parse.urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme != "tcp":  # tls://, ws://: distributed's own connect
        return deadline_s
    expected = f"a Dask scheduler answering at {address} within {deadline_s:g} s"
    try:
        host, port = parts.hostname or "", parts.port
    except ValueError:
        raise InputError("scheduler", "an address tcp://HOST:PORT with a port number", address) from None
    if port is None:
        raise InputError("scheduler", "an address tcp://HOST:PORT with a port number", address)
    end = time.monotonic() + deadline_s
    try:
        sock = socket.create_connection((host, port), timeout=deadline_s)
    except TimeoutError:
        raise InputError("scheduler", expected, "no answer to the connection (a host that drops it?)") from None
    except OSError as exc:
        raise InputError("scheduler", expected, f"{type(exc).__name__}: {exc.strerror or exc}") from None
    try:
        with sock:
            got = b""
            while DASK_HANDSHAKE_KEY not in got:
                left = end - time.monotonic()
                if left <= 0:
                    raise InputError("scheduler", expected, "a connection that sent no Dask handshake "
                                     f"({len(got)} bytes; not a Dask scheduler?)")
                sock.settimeout(left)
                chunk = sock.recv(4096)
                if not chunk:
                    raise InputError("scheduler", expected, f"a connection closed after {len(got)} bytes "
                                     "without a Dask handshake")
                got += chunk
                if len(got) > 65536:
                    raise InputError("scheduler", expected, "a stream that is not a Dask handshake")
    except TimeoutError:
        raise InputError("scheduler", expected, "a connection that sent no Dask handshake (not a Dask "
                         "scheduler?)") from None
    except OSError as exc:
        raise InputError("scheduler", expected, f"{type(exc).__name__}: {exc.strerror or exc}") from None
    return max(0.1, end - time.monotonic())


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while processes are started (an ignored signal stays ignored across exec, and
    Python then installs no KeyboardInterrupt handler), as `ignore_sigint` does for the local pool."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _Quiet:
    """Dask's loggers at CRITICAL while a command uses the cluster (restored by `restore()`)."""

    PREFIXES = ("distributed", "tornado", "asyncio")

    def __init__(self) -> None:
        names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] in self.PREFIXES]
        self._levels = {n: logging.getLogger(n).level for n in {*names, *self.PREFIXES}}
        for n in self._levels:  # the children too: Dask's configuration gives some their own level
            logging.getLogger(n).setLevel(logging.CRITICAL)

    def restore(self) -> None:
        for n, level in self._levels.items():
            logging.getLogger(n).setLevel(level)


class DaskExecutor(_Closing):
    """The workers of a Dask cluster: one task per item, the results gathered as they finish (so a
    scheduler lost later keeps them), a worker lost mid-task has its tasks re-run elsewhere.

    Make it with `DaskExecutor.connect(spec)`; `close()` disconnects (and stops a `local:N` cluster).
    """

    def __init__(self, client, address: str, cluster=None, quiet: _Quiet | None = None) -> None:
        self._client = client
        self.address = address
        self._cluster = cluster
        self._quiet = quiet

    @classmethod
    def connect(cls, spec: str, connect_timeout_s: float | None = None,
                worker_wait_s: float | None = None) -> DaskExecutor:
        """Connect to the scheduler at `spec` ("tcp://HOST:PORT") or start `local:N` (a
        `distributed.LocalCluster` of N one-thread worker processes), wait for a worker and check
        the workers' versions.

        Raises:
            InputError: field "scheduler": distributed not installed, nobody answers at the
                address, no worker came, or a worker's versions differ from this machine's.
        """
        try:
            distributed = importlib.import_module("distributed")
        except ImportError as exc:
            raise InputError("scheduler", f"the Dask extra installed ({INSTALL_HINT})", str(exc)) from None
        quiet = _Quiet()  # the command says what went wrong in one line; Dask's own log would add tracebacks
        connect_timeout_s = CONNECT_TIMEOUT_S if connect_timeout_s is None else connect_timeout_s
        worker_wait_s = WORKER_WAIT_S if worker_wait_s is None else worker_wait_s
        cluster = None
        if spec.startswith("local:"):
            n = int(spec.partition(":")[2])
            with _sigint_ignored():  # the workers inherit it: Ctrl-C (the whole group) is the command's to handle
                cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                   dashboard_address=None, silence_logs=logging.CRITICAL)
            address = cluster.scheduler_address
            client = distributed.Client(cluster, set_as_default=False)
        else:
            address = spec
            try:
                left_s = probe(address, connect_timeout_s)  # one deadline: the handshake, then distributed's connect
                client = distributed.Client(address, timeout=left_s, set_as_default=False)
            except InputError:
                quiet.restore()
                raise
            except Exception as exc:  # distributed's own failures (CommClosedError, ...): one line
                quiet.restore()
                raise InputError("scheduler", f"a Dask scheduler answering at {address} within "
                                 f"{connect_timeout_s:g} s", f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
        ex = cls(client, address, cluster, quiet)
        try:
            try:
                client.wait_for_workers(1, timeout=worker_wait_s)
            except (OSError, TimeoutError):
                raise InputError("scheduler", f"a worker connected to {address} within {worker_wait_s:g} s",
                                 "none") from None
            check_versions(worker_versions(), client.run(worker_versions, on_error="return"))
        except BaseException:
            ex.close()
            raise
        return ex

    @property
    def slots(self) -> int:
        return max(1, sum(self._client.nthreads().values()))

    def workers(self) -> int:
        return len(self._client.nthreads())

    def describe(self) -> str:
        n = self.workers()
        return f"on {n} Dask worker{'s' if n != 1 else ''} at {self.address}"

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._client.close()
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close()
        if self._quiet is not None:
            self._quiet.restore()
            self._quiet = None

    def _busy(self) -> str:
        """The workers running items now, of those connected."""
        try:
            processing = self._client.processing()
        except Exception:  # the scheduler is going away: the loop says so next
            return ""
        return f"{sum(1 for tasks in processing.values() if tasks)} of {len(processing)} workers busy"

    def _lost(self) -> str:
        return f"the connection to the Dask scheduler at {self.address} was lost (client {self._client.status})"

    def map_ordered(self, fn: Callable, items: Sequence, progress=None, should_stop=None) -> list:
        distributed = importlib.import_module("distributed")
        stop = should_stop or (lambda: False)
        total = len(items)
        if total == 0:
            return []
        futures = self._client.map(fn, list(items), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: dict[int, Any] = {}
        pending = set(futures)
        finished = distributed.as_completed(futures, loop=self._client.loop)
        note, noted = "", float("-inf")
        resubmitted: dict[int, int] = {}

        def ordered() -> list:
            return [results[i] for i in sorted(results)]

        try:
            while pending:
                batch = list(finished.next_batch(block=False))
                if not batch:
                    if self._client.status != "running":
                        raise Lost(self._lost(), ordered())
                    if stop():
                        break
                    time.sleep(POLL_S)
                    continue
                ok = [f for f in batch if f.status == "finished"]
                bad = [f for f in batch if f.status == "error"]
                gone = [f for f in batch if f.status not in ("finished", "error")]
                if ok:
                    try:
                        values = self._client.gather(ok)
                    except Exception as exc:
                        raise Lost(f"the Dask scheduler at {self.address} went away while results came in "
                                   f"({type(exc).__name__})", ordered()) from None
                    for f, v in zip(ok, values):
                        results[index[f.key]] = v
                        f.release()
                    pending -= set(ok)
                    if progress:
                        now = time.monotonic()
                        if now - noted >= BUSY_EVERY_S or len(results) == total:
                            note, noted = self._busy(), now
                        progress(len(results), total, note)
                if bad:
                    bad[0].result()  # raises the item's own exception, as the local pool does
                if gone and self._client.status == "running":
                    # a result lost with the worker that held it (killed after it finished, before it
                    # was gathered): the item runs again, the same bytes, up to LOST_RETRIES times
                    for f in gone:
                        i = index.pop(f.key)
                        pending.discard(f)
                        resubmitted[i] = resubmitted.get(i, 0) + 1
                        if resubmitted[i] > LOST_RETRIES:
                            raise Lost(f"the Dask scheduler at {self.address} dropped item {i} "
                                       f"{resubmitted[i]} times ({f.status})", ordered())
                        again = self._client.submit(fn, items[i], pure=False)
                        index[again.key] = i
                        pending.add(again)
                        finished.add(again)
                elif gone:
                    raise Lost(self._lost(), ordered())
                if pending and stop():
                    break
        finally:
            if pending and self._client.status == "running":
                with contextlib.suppress(Exception):
                    self._client.cancel(list(pending))
        return ordered()


def parse_scheduler(text: str) -> str:
    """A scheduler address ("tcp://HOST:PORT", "HOST:PORT") or "local:N" (N >= 1), as given.

    Raises:
        InputError: field "scheduler".
    """
    if text.startswith("local:"):
        n = text.partition(":")[2]
        if not n.isdigit() or int(n) < 1:
            raise InputError("scheduler", "local:N with N >= 1 workers, or a scheduler address "
                             "(tcp://HOST:PORT)", text)
        return text
    if ":" not in text or text.endswith(":"):
        raise InputError("scheduler", "a scheduler address (tcp://HOST:PORT) or local:N", text)
    return text


@contextlib.contextmanager
def open_executor(scheduler: str | None, jobs: int = 1) -> Iterator[LocalProcesses | DaskExecutor]:
    """`jobs` local processes, or the Dask cluster `scheduler` names; closed on the way out.

    Raises:
        InputError: field "jobs" (>= 1; 1 with a scheduler) or "scheduler" (`DaskExecutor.connect`).
    """
    if scheduler is None:
        with LocalProcesses(jobs) as local:
            yield local
        return
    if jobs != 1:
        raise InputError("jobs", "1 with a scheduler (the cluster's workers run the items)", jobs)
    with DaskExecutor.connect(parse_scheduler(scheduler)) as dask_ex:
        yield dask_ex
