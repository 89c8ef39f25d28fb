"""`quad3dof run --connect`: the run streamed to a real Rerun gRPC server while it goes, and
the loop's observer that hands the rows over."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from quad3dof.cli import main
from quad3dof.control import designs
from quad3dof.control.base import TorqueCommander
from quad3dof.scenarios import loader
from quad3dof.twin import loop
from quad3dof.twin.mixer import Mixer

from support import rig as compiled_rig

WAIT_S = 30.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _group_members(pgid: int) -> list[int]:
    """Live (not zombie) processes of a process group, from /proc."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) ": state ppid pgrp ...
        if int(fields[2]) == pgid and fields[0] != "Z":
            pids.append(int(entry.name))
    return pids


def _stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM to the server's whole process group (the rerun_cli wrapper and the rerun
    binary it starts), SIGKILL to what is left after a while; then every member is gone."""
    pgid = proc.pid  # start_new_session: the group is the wrapper's pid
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pgid, sig)
        deadline = time.monotonic() + 10.0
        while _group_members(pgid) and time.monotonic() < deadline:
            time.sleep(0.05)
        if not _group_members(pgid):
            break
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10.0)
    assert proc.poll() is not None and not _group_members(pgid), _group_members(pgid)


def _wait_listening(proc: subprocess.Popen, port: int, log: Path) -> None:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"rerun server exited: {log.read_text()[-2000:]}"
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return
        time.sleep(0.1)
    raise AssertionError(f"rerun server not listening on {port} after {WAIT_S} s: {log.read_text()[-2000:]}")


def _per_tick_rows(path: Path) -> tuple[Counter, set[str], int]:
    """Rows per non-static entity of the recording, the static entities, and the number of
    blueprint stores (the file may be one a server is still writing: read as a stream)."""
    reader = RrdReader(str(path))
    rows, static = Counter(), set()
    for chunk in reader.stream().to_chunks():
        if chunk.is_static:
            static.add(str(chunk.entity_path))
        else:
            rows[str(chunk.entity_path)] += chunk.num_rows
    return rows, static, len(reader.blueprints())


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the server's file, read while it is open
def test_run_connect_streams_the_run_to_a_rerun_server(tmp_path):
    """A `rerun --save` process is a gRPC server that writes what it receives to a file:
    after the run, the file holds every per-tick entity of the run's .rrd with all its rows,
    the meshes, the provenance and a blueprint."""
    port = _free_port()
    got, log = tmp_path / "received.rrd", tmp_path / "server.log"
    with log.open("w") as sink:
        server = subprocess.Popen([sys.executable, "-m", "rerun_cli", "--port", str(port), "--save", str(got)],
                                  stdout=sink, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                  start_new_session=True)
    try:
        _wait_listening(server, port, log)
        out = tmp_path / "out"
        code = main(["run", "regulation", "--duration", "2", "--connect", f"rerun+http://127.0.0.1:{port}/proxy",
                     "--out", str(out)])
        assert code == 1  # 2 s is too short to settle: criteria fail, outputs written
        want, want_static, _ = _per_tick_rows(out / "regulation.rrd")
        assert want["/angles/roll_deg"] == 100 and want["/rig/quad"] == 100
        deadline = time.monotonic() + WAIT_S
        while True:  # the server writes what it received a moment later
            try:
                rows, static, blueprints = _per_tick_rows(got)
            except Exception:  # noqa: BLE001 - not there yet, or a message half written
                rows, static, blueprints = Counter(), set(), 0
            if rows == want or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        assert rows == want
        assert want_static <= static and "/provenance" in static and "/rig/quad/arm1" in static
        assert blueprints >= 1
    finally:
        _stop_group(server)


def test_connect_without_a_viewer_exits_2_before_simulating(tmp_path, capsys):
    port = _free_port()  # nothing listens there
    out = tmp_path / "out"
    code = main(["run", "regulation", "--duration", "2", "--connect", f"rerun+http://127.0.0.1:{port}/proxy",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("quad3dof: error: --connect:") and str(port) in err
    assert not out.exists()


def test_connect_refuses_a_url_that_is_not_a_viewers(tmp_path, capsys):
    assert main(["run", "regulation", "--connect", "http://127.0.0.1:9876/", "--out", str(tmp_path)]) == 2
    assert "--connect: expected a Rerun viewer URL" in capsys.readouterr().err


def test_the_observer_sees_every_row_as_the_loop_writes_it():
    """Called once per tick with the rows so far; the rows it can read are the run's."""
    sc = loader.find("regulation")
    plan = dataclasses.replace(sc.plan, duration_s=1.0)
    rig = compiled_rig(sc.variant)
    commander = TorqueCommander(designs.design(sc.controller, rig, plan.rate_hz).controller, Mixer(rig.rotors))
    counts, roll, whole = [], [], []

    def observer(rows: int, live: loop.LiveRows) -> None:
        counts.append(rows)
        roll.append(live.trajectory(rows - 1, rows).state[0, 0])
        if rows == 50:
            whole.append(live.trajectory(0, rows))

    traj = loop.simulate(rig, plan, commander, observer=observer)
    assert counts == list(range(1, 51))
    np.testing.assert_array_equal(roll, traj.state[:, 0])
    for name in ("t_s", "state", "measured", "ref", "omega_cmd_rpm", "omega_rpm", "torque_cmd_nm", "poses"):
        np.testing.assert_array_equal(getattr(whole[0], name), getattr(traj, name), err_msg=name)
    same = loop.simulate(rig, plan, commander)
    for f in dataclasses.fields(traj):
        a, b = getattr(traj, f.name), getattr(same, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
