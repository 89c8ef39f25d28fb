"""Reproducibility (same inputs and seed, same bytes and same recording content, whatever
the job count) and crash safety (SIGINT/SIGTERM leave a readable partial run marked
incomplete, SIGKILL leaves no file under a final name)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from quad3dof.cli import main

#: Rerun's bookkeeping, which differs between equal runs: row ids (time-based TUIDs) and
#: the automatic wall-clock / log-call timelines.
BOOKKEEPING = {"rerun.controls.RowId", "log_time", "log_tick"}


def recording_content(path: Path) -> dict:
    """Everything a .rrd holds except Rerun's bookkeeping: per store (kind, application id and,
    for recordings, the recording id; the blueprint store's id is random) and per entity,
    component set and staticness, the sorted rows of (time indices, component values).
    Chunk boundaries and ids do not enter."""
    reader = RrdReader(str(path))
    out = {}
    for entry in [*reader.recordings(), *reader.blueprints()]:
        rows: dict = {}
        for chunk in reader.stream(store=entry).to_chunks():
            batch = chunk.to_record_batch()
            names = [n for n in batch.schema.names if n not in BOOKKEEPING]
            cols = [batch.column(n).to_pylist() for n in names]
            key = (str(chunk.entity_path), chunk.is_static, tuple(names))
            rows.setdefault(key, []).extend(json.dumps(list(r), default=str) for r in zip(*cols))
        store = (entry.kind, entry.application_id, entry.recording_id if entry.kind == "recording" else "")
        out[store] = {k: sorted(v) for k, v in rows.items()}
    return out


def _run(out: Path, *args: str) -> int:
    return main(["run", "regulation", "--out", str(out), "--duration", "2", *args])


def test_same_seed_same_bytes_and_recording_content(tmp_path):
    a, b, c, d = (tmp_path / x for x in "abcd")
    assert _run(a, "--seed", "4") == _run(b, "--seed", "4") == _run(c, "--seed", "5") == 1
    assert _run(d, "--seed", "4", "--controller", "pid") == 1
    for name in ("regulation.csv", "regulation.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
        assert (a / name).read_bytes() != (c / name).read_bytes(), name  # the seed matters
    ra, rb, rc = (recording_content(x / "regulation.rrd") for x in (a, b, c))
    assert ra == rb
    assert ra != rc
    # only sim-time, no wall clock, in the data
    reader = RrdReader(str(a / "regulation.rrd"))
    names = {n for ch in reader.stream().to_chunks() for n in ch.to_record_batch().schema.names}
    assert "sim_time" in names and not names & {"log_time", "log_tick"}
    # the summary records the versions, the seed and the recording's id; other cells, other ids
    sa, sc, sd = (json.loads((x / "regulation.json").read_text()) for x in (a, c, d))
    assert {"quad3dof", "mujoco", "numpy", "scipy", "python-control", "rerun-sdk"} <= set(sa["versions"])
    assert sa["settings"]["seed"] == 4 and sa["complete"] is True
    assert sa["recording_id"] == reader.recordings()[0].recording_id
    assert len({sa["recording_id"], sc["recording_id"], sd["recording_id"]}) == 3
    # ... and so does the recording
    prov = [c for c in reader.stream().to_chunks() if str(c.entity_path) == "/provenance"]
    text = json.loads(prov[0].to_record_batch().column("TextDocument:text").to_pylist()[0][0])
    assert text["settings"] == sa["settings"] and text["versions"] == sa["versions"]


def test_comparison_recording_is_the_same_with_any_job_count(tmp_path):
    comp = tmp_path / "tiny.toml"
    comp.write_text('kind = "comparison"\nname = "tiny"\ncontrollers = ["lqr", "pid"]\n'
                    'scenarios = ["regulation"]\nsamples = 2\nseed = 3\n')
    for jobs, where in (("1", "a"), ("2", "b")):
        assert main(["run", str(comp), "--duration", "1", "--out", str(tmp_path / where), "--jobs", jobs]) == 0
    for name in ("tiny.json", "tiny.csv", "tiny.md", "tiny_regulation.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert recording_content(tmp_path / "a" / "tiny.rrd") == recording_content(tmp_path / "b" / "tiny.rrd")
    summary = json.loads((tmp_path / "a" / "tiny.json").read_text())
    assert summary["settings"]["seed"] == 3 and "scipy" in summary["versions"] and summary["complete"] is True
    assert f"quad3dof {summary['versions']['quad3dof']}" in (tmp_path / "a" / "tiny.md").read_text()
    # every cell has its own seed; no cell writes a file of its own
    assert sorted((r["controller"], r["seed"]) for r in summary["runs"]) == [("lqr", 3), ("lqr", 4), ("pid", 3),
                                                                            ("pid", 4)]
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == sorted(
        ["tiny.json", "tiny.csv", "tiny.md", "tiny_regulation.png", "tiny.rrd"])


def test_recording_ids_follow_the_settings():
    from quad3dof.cli.recording import recording_id

    base = {"controller": "lqr", "seed": 1, "duration_s": 30.0}
    assert recording_id("regulation", 1, base) == recording_id("regulation", 1, dict(base))
    assert recording_id("regulation", 1, base) != recording_id("regulation", 1, {**base, "controller": "pid"})
    assert recording_id("regulation", 1, base) != recording_id("regulation", 2, base)


# --- crash safety ------------------------------------------------------------------------------

@pytest.fixture
def children():
    """Subprocesses to kill if a test fails before they end (a failing stop must not leave a
    3600 s run behind)."""
    procs: list[subprocess.Popen] = []
    yield procs
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()


def _start(out: Path, *extra: str) -> subprocess.Popen:
    """A long run in a subprocess, returned once its loop has ticked (its stderr says so)."""
    p = subprocess.Popen([sys.executable, "-m", "quad3dof", "run", "regulation", "--duration", "3600",
                          "--out", str(out), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=out.parent)
    line = p.stderr.readline()
    assert "simulating 3600 s" in line, line + p.stderr.read()
    return p


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_leaves_a_readable_partial_run(tmp_path, children, sig, code):
    out = tmp_path / "out"
    p = _start(out)
    children.append(p)
    time.sleep(0.4)  # ~60 s simulated
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert signal.Signals(sig).name in err and "Traceback" not in err
    summary = json.loads((out / "regulation.json").read_text())
    assert summary["complete"] is False and summary["status"] == "interrupted"
    rows = len((out / "regulation.csv").read_text().splitlines()) - 1
    assert 0 < rows < 180000
    assert summary["metrics"]["duration_s"] == pytest.approx(rows / 50.0)
    reader = RrdReader(str(out / "regulation.rrd"))
    n = sum(c.num_rows for c in reader.stream().to_chunks()
            if str(c.entity_path) == "/angles/roll_deg" and not c.is_static)  # (the static one: its line style)
    assert n == rows  # the recording holds the run up to the interruption
    assert not list(out.glob(".*.part"))


def test_sigkill_while_writing_leaves_no_final_file(tmp_path, children):
    out = tmp_path / "out"
    p = _start(out)
    children.append(p)
    time.sleep(1.0)  # ~150 s simulated: the recording takes a while to write
    p.send_signal(signal.SIGINT)  # stop simulating and start writing ...
    deadline = time.monotonic() + 30
    while not list(out.glob(".regulation.rrd.*.part")) and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.001)
    os.kill(p.pid, signal.SIGKILL)  # ... and die in the middle of it
    p.communicate(timeout=30)
    assert p.returncode == -signal.SIGKILL
    finals = sorted(x.name for x in out.iterdir() if not x.name.startswith("."))
    assert finals == [], finals
    assert all(x.name.endswith(".part") for x in out.iterdir())


def _sigterm_after_start(children, cwd, started: str, *args: str) -> str:
    """Start `quad3dof ARGS`, wait for its start line, SIGTERM it 1 s later; its stderr (exit 143,
    no traceback asserted)."""
    p = subprocess.Popen([sys.executable, "-m", "quad3dof", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=cwd)
    children.append(p)
    line = p.stderr.readline()
    assert started in line, line + p.stderr.read()
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    assert "Traceback" not in err
    return err


@pytest.mark.slow
def test_sigterm_stops_a_comparison_and_keeps_the_finished_runs(tmp_path, children):
    comp = tmp_path / "long.toml"
    comp.write_text('kind = "comparison"\nname = "long"\ncontrollers = ["lqr", "pid"]\n'
                    'scenarios = ["regulation"]\nsamples = 50\nseed = 0\n')
    out = tmp_path / "out"
    _sigterm_after_start(children, tmp_path, "100 runs in 2 processes",
                         "run", str(comp), "--jobs", "2", "--duration", "20", "--out", str(out))
    summary = json.loads((out / "long.json").read_text())
    assert summary["complete"] is False and summary["runs_total"] == 100
    assert summary["runs_done"] == len(summary["runs"]) < 100
    assert len((out / "long.csv").read_text().splitlines()) == 1 + summary["runs_done"]
    assert (out / "long.md").read_text().startswith("**Incomplete: stopped by SIGTERM")
    assert (out / "long.rrd").exists() and not list(out.glob(".*.part"))


def test_toml_results_carry_versions_their_readers_ignore(tmp_path):
    import tomllib

    from quad3dof.cli.common import versions
    from quad3dof.identification import rigfile
    from quad3dof.core import tomlfile

    from quad3dof.twin import calibration, variants

    text = tomlfile.dumps({"versions": versions()})
    assert {"quad3dof", "mujoco", "numpy", "scipy", "python-control"} <= set(tomllib.loads(text)["versions"])
    doc = tomllib.loads(variants.IDENTIFIED_PATH.read_text())
    doc["versions"] = {"quad3dof": "0.0.0-other", "mujoco": "9.9.9"}  # another build's
    rig = tmp_path / "rig.toml"
    rig.write_text(tomlfile.dumps(doc))
    assert rigfile.read_gamma(rig) == rigfile.read_gamma(variants.IDENTIFIED_PATH)  # the reader ignores them
    assert calibration.load(rig).parameters == calibration.load(variants.IDENTIFIED_PATH).parameters


def test_tune_recording_is_reproducible_and_its_id_follows_the_task(tmp_path):
    args = ["tune", "--controller", "lqr", "--ants", "3", "--iterations", "2", "--duration", "3", "--confirm", "1"]
    assert main([*args, "--out", str(tmp_path / "a.toml")]) == 0
    assert main([*args, "--out", str(tmp_path / "b.toml")]) == 0
    assert (tmp_path / "a.toml").read_bytes() == (tmp_path / "b.toml").read_bytes()
    assert "[versions]" in (tmp_path / "a.toml").read_text()
    assert recording_content(tmp_path / "a.rrd") == recording_content(tmp_path / "b.rrd")
    from quad3dof.cli.recording import recording_id

    prov = [c for c in RrdReader(str(tmp_path / "a.rrd")).stream().to_chunks() if str(c.entity_path) == "/provenance"]
    settings = json.loads(prov[0].to_record_batch().column("TextDocument:text").to_pylist()[0][0])["settings"]
    assert settings["task"]["duration_s"] == 3.0 and "confirm" not in settings
    assert RrdReader(str(tmp_path / "a.rrd")).recordings()[0].recording_id == recording_id("tune/lqr", 0, settings)


def test_sigint_ends_a_tune_with_the_best_point_so_far(tmp_path, children):
    """Ctrl-C reaches the whole process group (the workers ignore it): the search ends after
    the current iteration, the gains file says complete = false and loads, exit 130."""
    import tomllib

    from quad3dof.tuning import tune

    out = tmp_path / "g.toml"
    p = subprocess.Popen([sys.executable, "-m", "quad3dof", "tune", "--controller", "lqir-dg", "--iterations", "100000",
                          "--duration", "5", "--jobs", "2", "--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True)
    children.append(p)
    line = p.stderr.readline()
    assert "searching (100000 iterations" in line, line + p.stderr.read()
    time.sleep(0.5)
    os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: parent and workers
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted by SIGINT" in err
    doc = tomllib.loads(out.read_text())
    assert doc["tune"]["complete"] is False and 0 < doc["tune"]["nit"] < 100000
    assert doc["tune"]["message"] == "stopped by the callback"
    assert len(doc["history"]["best_cost"]) == doc["tune"]["nit"]
    assert tune.load_gains(out)[0] == "lqir-dg"
    assert out.with_suffix(".rrd").exists() and not list(tmp_path.glob(".*.part"))


def test_sigterm_stops_the_fault_matrix_and_keeps_the_finished_cells(tmp_path, children):
    from quad3dof.scenarios import faultmatrix

    out = tmp_path / "out"
    total = (3 * len(faultmatrix.MATRIX) + 1) * len(faultmatrix.MAIN_CONTROLLERS)  # 3 levels + the baseline
    err = _sigterm_after_start(children, tmp_path, f"{total} cells in 2 processes", "faults", "--jobs", "2",
                               "--out", str(out))
    assert "interrupted by SIGTERM" in err
    summary = json.loads((out / "faults.json").read_text())
    assert summary["complete"] is False and summary["cells_total"] == total
    assert summary["cells_done"] == len(summary["cells"]) < total
    assert len((out / "faults.csv").read_text().splitlines()) == 1 + summary["cells_done"]
    assert (out / "faults.md").read_text().startswith("**Incomplete: stopped by SIGTERM")
    assert not list(out.glob(".*.part"))
