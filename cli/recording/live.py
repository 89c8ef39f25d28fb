"""`LiveStream`: the run's entities sent to a running viewer while the run goes (`quad3dof run
--connect`): the loop's observer hands it the rows, and it sends the new ones in one batch
per entity every `LIVE_BATCH_S` of wall time; the .rrd is written at the end as without it."""

from __future__ import annotations

import dataclasses
import socket
import time
import urllib.parse
import uuid

import numpy as np
import rerun as rr

from quad3dof.core.errors import InputError
from quad3dof.twin.loop import RECORDED_BODIES, LiveRows, Trajectory
from quad3dof.twin.model import Rig
from quad3dof.cli.recording.layout import blueprint, provenance, send_blueprint, series_styles, stream
from quad3dof.cli.recording.runs import log_faults, log_meshes, series


#: wall time between two live batches [s]
LIVE_BATCH_S = 0.25

#: how long connecting to a viewer, and flushing to it at the end, may take [s]
LIVE_TIMEOUT_S = 5.0

#: the default port of each viewer URL scheme Rerun accepts
_SCHEME_PORTS = {"rerun": 443, "rerun+http": 80, "rerun+https": 443}

def viewer_address(url: str) -> tuple[str, int]:
    """The host and port of a Rerun viewer URL (rerun://, rerun+http:// or rerun+https://,
    path /proxy, as `RecordingStream.connect_grpc` takes); InputError for any other text."""
    expected = "a Rerun viewer URL like rerun+http://127.0.0.1:9876/proxy"
    parts = urllib.parse.urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        raise InputError("--connect", expected, url) from None
    if parts.scheme not in _SCHEME_PORTS or not parts.hostname or parts.path != "/proxy":
        raise InputError("--connect", expected, url)
    return parts.hostname, port or _SCHEME_PORTS[parts.scheme]

def rows_from(traj: Trajectory, start: int) -> Trajectory:
    """The trajectory's rows from `start` on (the per-tick arrays sliced; faults kept)."""
    return dataclasses.replace(traj, **{f.name: getattr(traj, f.name)[start:] for f in dataclasses.fields(traj)
                                        if isinstance(getattr(traj, f.name), np.ndarray)})

class LiveStream:
    """A run streamed to a running Rerun viewer while it goes: the entities, paths and
    blueprint of `write`, sent in batches (one `send_columns` per entity every
    LIVE_BATCH_S of wall time, from the loop's observer), the rest at `finish`.

    The stream has a recording id of its own (a fresh one per run), so that the .rrd written
    at the end does not merge into it when opened in the same viewer.  A stream that fails
    after connecting never stops the run: `finish` says what went wrong.

    Use as a context manager (the stream is disconnected on leaving it, whatever happened):

        with LiveStream(url) as live:
            traj = simulate(..., observer=live.observe)
            problem = live.finish(rig, traj, settings, versions)

    Args:
        url: the viewer's gRPC URL (e.g. rerun+http://127.0.0.1:9876/proxy).

    Raises:
        InputError: the URL is not a viewer URL, or nothing listens there (one line, exit 2).
    """

    def __init__(self, url: str) -> None:
        host, port = viewer_address(url)
        try:
            socket.create_connection((host, port), timeout=LIVE_TIMEOUT_S).close()
        except OSError as exc:
            raise InputError("--connect", f"a running Rerun viewer at {url} (start one with `rerun`)",
                             f"none ({exc.strerror or exc})") from None
        self.url = url
        self._rid = str(uuid.uuid4())
        self._rec = stream(self._rid)
        self._rec.connect_grpc(url)
        self._started = False
        self._sent = 0
        self._last_s = time.monotonic()
        self._error: str | None = None

    def __enter__(self) -> LiveStream:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _start(self, rig: Rig, faults: bool) -> None:
        """Blueprint, coordinates and meshes, once, before the first rows."""
        self._started = True
        send_blueprint(self._rec, self._rid, blueprint(rig.free, False, faults))
        series_styles(self._rec, rig.free, False)
        self._rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log_meshes(self._rec, rig, "rig", RECORDED_BODIES)

    def observe(self, rows: int, live: LiveRows) -> None:
        """The loop's observer: every LIVE_BATCH_S of wall time, send the rows not sent yet."""
        if self._error is not None or (self._started and time.monotonic() - self._last_s < LIVE_BATCH_S):
            return
        try:
            if not self._started:
                self._start(live.rig, bool(live.plan.faults))
            series(self._rec, live.rig, live.trajectory(self._sent, rows))
        except Exception as exc:  # noqa: BLE001 - a failing live view must not stop the run
            self._error = f"{type(exc).__name__}: {exc}"
            return
        self._sent, self._last_s = rows, time.monotonic()

    def finish(self, rig: Rig, traj: Trajectory, settings: dict | None = None,
               versions: dict | None = None) -> str | None:
        """Send the rows not sent yet, the fault windows and the provenance, and wait (at most
        LIVE_TIMEOUT_S) until the viewer has them.  Returns None, or what went wrong."""
        if self._error is None:
            try:
                if not self._started:
                    self._start(rig, bool(traj.faults))
                if self._sent < len(traj.t_s):
                    series(self._rec, rig, rows_from(traj, self._sent))
                    self._sent = len(traj.t_s)
                log_faults(self._rec, traj)
                provenance(self._rec, settings, versions)
                self._rec.flush(timeout_sec=LIVE_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - the run's outputs are written regardless
                self._error = f"{type(exc).__name__}: {exc}"
        return self._error

    def close(self) -> None:
        """Disconnect (pending data is dropped after Rerun's own shutdown timeout)."""
        try:
            self._rec.disconnect()
        except Exception:  # noqa: BLE001 - nothing more to do for a stream that is gone
            pass
