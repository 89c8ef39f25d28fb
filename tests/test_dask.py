"""The batch commands on a Dask cluster: the same bytes as `--jobs 1` on `local:N` and on a
scheduler and workers started by hand on 127.0.0.1 (`dask scheduler`, `dask worker`), also when a
worker is killed mid-run; the cluster's faults (unreachable, lost, SIGINT, another version, the
extra missing) end with the exit status and the one line the CLI promises."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from importlib.util import find_spec
from pathlib import Path

import pytest

from quad3dof.cli import main
from quad3dof.scenarios import executors
from quad3dof.core.errors import InputError

HAVE_DASK = find_spec("distributed") is not None
needs_dask = pytest.mark.skipif(not HAVE_DASK, reason="the Dask extra is not installed (pip install "
                                                      "'quad3dof[dask]'; `.[test]` pulls it)")
DASK = shutil.which("dask", path=str(Path(sys.executable).parent)) if HAVE_DASK else None
TINY = ('kind = "comparison"\nname = "tiny"\ncontrollers = ["lqr", "pid"]\nscenarios = ["regulation"]\n'
        'samples = 8\nseed = 3\n')
OUTPUTS = ("tiny.csv", "tiny.json", "tiny.md", "tiny_regulation.png")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class HandCluster:
    """`dask scheduler` and `dask worker`s on 127.0.0.1, each in its own process group (killed whole)."""

    def __init__(self, folder: Path, workers: int) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.folder = folder
        self.scheduler: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []
        self._start(workers)

    def _spawn(self, *args: str) -> subprocess.Popen:
        log = open(self.folder / f"{args[0]}-{time.monotonic_ns()}.log", "w")  # noqa: SIM115 closed with the process
        return subprocess.Popen([DASK or "dask", *args], cwd=self.folder, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)

    def _start(self, workers: int) -> None:
        self.scheduler = self._spawn("scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                     "--no-dashboard")
        self.workers = [self._spawn("worker", self.address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard")
                        for _ in range(workers)]
        import distributed

        with distributed.Client(self.address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=90)

    def kill(self, p: subprocess.Popen) -> None:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)

    def processes(self) -> list[subprocess.Popen]:
        return [p for p in (self.scheduler, *self.workers) if p is not None]

    def stop(self) -> None:
        for p in self.processes():
            self.kill(p)


def _group_alive(pgid: int) -> bool:
    """Any process of the group that is not a zombie (a killed grandchild waits for init to reap it)."""
    import psutil

    for proc in psutil.process_iter(["pid", "status"]):
        with contextlib.suppress(psutil.Error):
            if os.getpgid(proc.info["pid"]) == pgid and proc.info["status"] != psutil.STATUS_ZOMBIE:
                return True
    return False


@pytest.fixture
def hand_cluster(tmp_path):
    """A scheduler and 2 workers, killed (whole process groups) at the end whatever happened;
    the test after it checks none is left."""
    made: list[HandCluster] = []

    def start(workers: int = 2) -> HandCluster:
        made.append(HandCluster(tmp_path, workers))
        return made[-1]

    yield start
    for c in made:
        c.stop()
        assert all(p.poll() is not None for p in c.processes())
        for p in c.processes():  # the whole group goes: no worker process outlives its nanny
            deadline = time.monotonic() + 20
            while _group_alive(p.pid) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert not _group_alive(p.pid), f"process group {p.pid} ({p.args}) still running"


@pytest.fixture
def tiny(tmp_path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def _compare(tiny: Path, out: Path, *extra: str) -> int:
    return main(["run", str(tiny), "--samples", "2", "--duration", "1", "--no-record", "--out", str(out), *extra])


def _same(a: Path, b: Path) -> None:
    for name in OUTPUTS:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def _children() -> list:
    import psutil  # distributed's own dependency

    out = []
    for c in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):  # multiprocessing's resource tracker lives as long as this process
            if c.status() != psutil.STATUS_ZOMBIE and "resource_tracker" not in " ".join(c.cmdline()):
                out.append(c)
    return out


@pytest.mark.slow
@needs_dask
def test_local_cluster_writes_the_bytes_of_one_job_and_stops_its_workers(tmp_path, tiny, capsys):
    assert _compare(tiny, tmp_path / "one", "--jobs", "1") == 0
    capsys.readouterr()
    assert _compare(tiny, tmp_path / "dask", "--scheduler", "local:2") == 0
    err = capsys.readouterr().err
    assert "tiny: 4 runs on 2 Dask workers at tcp://127.0.0.1:" in err
    _same(tmp_path / "one", tmp_path / "dask")
    summary = json.loads((tmp_path / "dask" / "tiny.json").read_text())
    assert summary["complete"] is True and summary["settings"]["samples"] == 2  # --samples overrode the file's 8
    assert sorted((r["controller"], r["seed"]) for r in summary["runs"]) == [("lqr", 3), ("lqr", 4), ("pid", 3),
                                                                            ("pid", 4)]
    deadline = time.monotonic() + 10
    while _children() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _children() == []  # the LocalCluster's workers stopped with the command


@pytest.mark.slow
@needs_dask
def test_a_hand_started_cluster_writes_the_same_bytes_even_when_a_worker_is_killed(tmp_path, tiny, hand_cluster,
                                                                                   monkeypatch, capsys):
    from quad3dof.cli import progress, run

    assert _compare(tiny, tmp_path / "one", "--jobs", "1") == 0
    cluster = hand_cluster(2)
    assert _compare(tiny, tmp_path / "hand", "--scheduler", cluster.address) == 0
    _same(tmp_path / "one", tmp_path / "hand")
    # 12 runs; once the first results are in, SIGKILL one worker (and its nanny): its tasks re-run elsewhere
    seen: list[tuple[int, str]] = []

    class KillOnFirst(progress.Progress):
        def __call__(self, done, total, note=""):
            seen.append((done, note))
            if len(seen) == 1:
                cluster.kill(cluster.workers[0])
            super().__call__(done, total, note)

    monkeypatch.setattr(run, "Progress", KillOnFirst)
    args = ["run", str(tiny), "--samples", "6", "--duration", "2", "--no-record"]
    assert main([*args, "--out", str(tmp_path / "killed"), "--scheduler", cluster.address]) == 0
    assert cluster.workers[0].poll() is not None and seen[-1][0] == 12
    assert seen[0][1].endswith("of 2 workers busy") and seen[-1][1].endswith("of 1 workers busy")
    monkeypatch.setattr(run, "Progress", progress.Progress)
    assert main([*args, "--out", str(tmp_path / "one12"), "--jobs", "1"]) == 0
    for name in OUTPUTS:
        assert (tmp_path / "killed" / name).read_bytes() == (tmp_path / "one12" / name).read_bytes(), name


@pytest.mark.slow
@needs_dask
def test_the_scheduler_lost_mid_run_writes_the_finished_runs_incomplete(tmp_path, tiny, hand_cluster, monkeypatch,
                                                                        capsys):
    from quad3dof.cli import progress, run

    cluster = hand_cluster(1)

    class KillScheduler(progress.Progress):
        def __call__(self, done, total, note=""):
            if cluster.scheduler is not None and cluster.scheduler.poll() is None:
                cluster.kill(cluster.scheduler)
            super().__call__(done, total, note)

    monkeypatch.setattr(run, "Progress", KillScheduler)
    out = tmp_path / "lost"
    code = main(["run", str(tiny), "--samples", "8", "--duration", "2", "--no-record", "--out", str(out),
                 "--scheduler", cluster.address])
    err = capsys.readouterr().err
    assert code == 1, err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"quad3dof: tiny: the connection to the Dask scheduler at {cluster.address} was lost"), err
    summary = json.loads((out / "tiny.json").read_text())
    assert summary["complete"] is False and 1 <= summary["runs_done"] < 16 == summary["runs_total"]
    assert len((out / "tiny.csv").read_text().splitlines()) == 1 + summary["runs_done"]
    assert (out / "tiny.md").read_text().startswith("**Incomplete: the cluster was lost")


@pytest.mark.slow
@needs_dask
def test_sigint_cancels_the_clusters_futures_and_writes_the_finished_runs(tmp_path, tiny, hand_cluster):
    import distributed

    cluster = hand_cluster(2)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "quad3dof", "run", str(tiny), "--samples", "40", "--duration", "5",
                          "--no-record", "--out", str(out), "--scheduler", cluster.address],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        line = p.stderr.readline()
        assert "tiny: 80 runs on 2 Dask workers" in line, line + p.stderr.read()
        time.sleep(3.0)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130 and "Traceback" not in err, err
    summary = json.loads((out / "tiny.json").read_text())
    assert summary["complete"] is False and summary["runs_done"] < 80
    assert (out / "tiny.md").read_text().startswith("**Incomplete: stopped by SIGINT")
    with distributed.Client(cluster.address, timeout=10, set_as_default=False) as client:
        deadline = time.monotonic() + 10
        while any(client.processing().values()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(client.processing().values())  # the futures were cancelled: nothing runs on


@pytest.mark.slow
@needs_dask
def test_ctrl_c_to_the_whole_group_stops_a_local_cluster_quietly(tmp_path, tiny):
    """Ctrl-C reaches every process of the terminal's group, the LocalCluster's workers too: they
    ignore it (no KeyboardInterrupt tracebacks), the command writes the finished runs, exits 130
    and leaves no process behind."""
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "quad3dof", "run", str(tiny), "--samples", "40", "--duration", "5",
                          "--no-record", "--out", str(out), "--scheduler", "local:2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True)
    try:
        line = p.stderr.readline()
        assert "tiny: 80 runs on 2 Dask workers" in line, line + p.stderr.read()
        time.sleep(3.0)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130 and "Traceback" not in err and "KeyboardInterrupt" not in err, err
    summary = json.loads((out / "tiny.json").read_text())
    assert summary["complete"] is False and summary["runs_done"] < 80
    deadline = time.monotonic() + 20
    while _group_alive(p.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _group_alive(p.pid)


@pytest.mark.slow
@needs_dask
def test_workers_of_another_version_are_refused_naming_both(tmp_path, tiny, hand_cluster, monkeypatch, capsys):
    cluster = hand_cluster(1)
    monkeypatch.setattr(executors, "__version__", "9.9.9")  # this side; the workers report the installed one
    assert _compare(tiny, tmp_path / "x", "--scheduler", cluster.address) == 2
    err = capsys.readouterr().err.strip().splitlines()
    import quad3dof

    assert len(err) == 1 and err[0].startswith("quad3dof: error: --scheduler: expected workers with quad3dof 9.9.9 "
                                               f"(as here), found 'quad3dof {quad3dof.__version__} on tcp://"), err
    assert not (tmp_path / "x").exists()


@needs_dask
def test_an_unreachable_scheduler_is_one_line_naming_the_address(tmp_path, tiny, monkeypatch, capsys):
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 0.5)
    address = f"tcp://127.0.0.1:{_free_port()}"  # nobody listens there
    t0 = time.monotonic()
    assert _compare(tiny, tmp_path / "x", "--scheduler", address) == 2
    assert time.monotonic() - t0 < 20
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"quad3dof: error: --scheduler: expected a Dask scheduler answering "
                                               f"at {address} within 0.5 s, found "), err


@needs_dask
def test_a_closed_port_is_refused_at_once_within_the_stated_deadline(tmp_path, tiny, capsys):
    address = f"tcp://127.0.0.1:{_free_port()}"  # the default 5 s deadline: a refusal needs no waiting
    t0 = time.monotonic()
    assert _compare(tiny, tmp_path / "x", "--scheduler", address) == 2
    assert time.monotonic() - t0 < executors.CONNECT_TIMEOUT_S
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ConnectionRefusedError" in err[0] and f"within {executors.CONNECT_TIMEOUT_S:g} s" in err[0]


@needs_dask
def test_a_web_server_at_the_address_is_one_line_within_the_deadline(tmp_path, tiny, monkeypatch, capsys):
    """A service that accepts and waits for a request (an HTTP server on the loopback) hung the
    connect forever: the handshake it never sends is now part of the deadline."""
    import http.server
    import threading

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    address = f"tcp://127.0.0.1:{server.server_address[1]}"
    try:
        t0 = time.monotonic()
        assert _compare(tiny, tmp_path / "x", "--scheduler", address) == 2
        assert time.monotonic() - t0 < 5
    finally:
        server.shutdown()
        server.server_close()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"quad3dof: error: --scheduler: expected a Dask scheduler answering "
                                               f"at {address} within 1 s, found ") and "no Dask handshake" in err[0]
    assert not (tmp_path / "x").exists()


def test_workers_of_the_same_version_with_other_files_are_refused():
    here = executors.worker_versions()
    assert len(here["quad3dof files"]) == 64 and executors.package_digest() == here["quad3dof files"]
    edited = {**here, "quad3dof files": "0" * 64}  # an edited install of the same version
    executors.check_versions(here, {"tcp://127.0.0.1:1": here})
    with pytest.raises(InputError, match="same quad3dof files") as err:
        executors.check_versions(here, {"tcp://127.0.0.1:1": edited})
    assert "000000000000 on tcp://127.0.0.1:1" in str(err.value)


def test_without_the_extra_the_scheduler_option_names_it(tmp_path, tiny, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed: `import distributed` fails
    for argv in (["run", str(tiny), "--out", str(tmp_path / "x")], ["faults", "--out", str(tmp_path / "y")]):
        assert main([*argv, "--scheduler", "local:2"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "pip install 'quad3dof[dask]'" in err[0] and err[0].startswith(
            "quad3dof: error: --scheduler: expected the Dask extra installed"), err


def test_scheduler_option_refusals(tiny, capsys):
    assert main(["run", str(tiny), "--scheduler", "local:0"]) == 2
    assert main(["run", str(tiny), "--scheduler", "nowhere"]) == 2
    assert main(["run", str(tiny), "--scheduler", "local:2", "--jobs", "2"]) == 2
    assert main(["run", "regulation", "--scheduler", "local:2"]) == 2
    assert main(["run", "regulation", "--samples", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == ("quad3dof: error: --scheduler: expected a Dask scheduler address (tcp://HOST:PORT) or "
                      "local:N (N >= 1 workers started here), found 'local:0'"), err
    assert err[1].endswith("found 'nowhere'")
    assert err[2] == ("quad3dof: error: --jobs: expected 1 with a scheduler (the cluster's workers run the items), "
                      "found 2")
    assert err[3].startswith("quad3dof: error: --scheduler: expected a comparison")
    assert err[4].startswith("quad3dof: error: --samples: expected a comparison")


PROBE = """
import sys
from quad3dof.cli import main
code = main(sys.argv[1:])
print("DASK", ",".join(sorted(m for m in ("dask", "distributed") if m in sys.modules)))
sys.exit(code)
"""


@pytest.mark.parametrize("argv,code", [(["list"], 0), (["run", "--help"], 0),
                                        (["run", "comparison", "--scheduler", "nowhere"], 2)])
def test_fast_paths_do_not_import_dask(argv, code):
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=60)
    assert proc.returncode == code, proc.stderr
    assert [x for x in proc.stdout.splitlines() if x.startswith("DASK")] == ["DASK "]


@pytest.mark.slow
@needs_dask
def test_tune_and_faults_on_a_cluster_write_the_bytes_of_one_job(tmp_path, hand_cluster):
    cluster = hand_cluster(2)
    for model in ("fast", "twin"):
        args = ["tune", "--controller", "lqr", "--ants", "4", "--iterations", "2", "--duration", "2", "--seed", "1",
                "--simulator", model, "--no-record", "--confirm", "1"]
        assert main([*args, "--out", str(tmp_path / f"{model}1.toml")]) == 0
        assert main([*args, "--scheduler", cluster.address, "--out", str(tmp_path / f"{model}d.toml")]) == 0
        assert (tmp_path / f"{model}1.toml").read_bytes() == (tmp_path / f"{model}d.toml").read_bytes(), model
    args = ["faults", "--controller", "lqr", "--fault", "rotor-thrust-loss", "--duration", "16"]
    assert main([*args, "--out", str(tmp_path / "f1")]) in (0, 1)
    assert main([*args, "--scheduler", cluster.address, "--out", str(tmp_path / "fd")]) in (0, 1)
    for name in ("faults.csv", "faults.json", "faults.md"):
        assert (tmp_path / "f1" / name).read_bytes() == (tmp_path / "fd" / name).read_bytes(), name


class _LosesOnCall:
    """An executor (in this process) whose cluster goes away on its n-th batch."""

    def __init__(self, n: int) -> None:
        self.n, self.calls, self.slots = n, 0, 2

    def describe(self) -> str:
        return "here"

    def map_ordered(self, fn, items, progress=None, should_stop=None):
        self.calls += 1
        if self.calls == self.n:
            raise executors.Lost("the test's cluster went away", [fn(items[0])])
        return [fn(i) for i in items]


def test_a_tune_that_loses_its_cluster_keeps_the_finished_iterations():
    """Lost in iteration 3: the result is the best point of iterations 1-2, which is what a
    2-iteration search with the same seed finds (a search's first iterations do not depend on how many follow)."""
    from quad3dof.tuning import tune

    task, _ = tune.plan_task("lqr", ("regulation",), 50.0, "itse", 2.0, "fast")
    lost = tune.tune(task, ants=4, iterations=5, seed=7, executor=_LosesOnCall(3))
    two = tune.tune(task, ants=4, iterations=2, seed=7)
    assert lost.lost == "the test's cluster went away" and two.lost is None
    assert lost.result.nit == 2 and lost.result.nfev == 8 and lost.result.status == 2
    assert lost.result.fun == two.result.fun and list(lost.result.x) == list(two.result.x)
    assert lost.result.message == "the cluster was lost: the test's cluster went away"
