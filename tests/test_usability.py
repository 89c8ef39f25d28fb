"""What a new user trips over: help that prints each default once, a run that owns its output
folder, a signal after the last tick, a replay that says why it drifts, a typo'd key, the
Quickstart, and git ignoring what the docs write."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from quad3dof.cli import main, run as run_cli
from quad3dof.scenarios import runner

from support import REPO

COMMANDS = ("run", "replay", "gains", "model", "identify", "compare", "convert", "tune", "faults", "export", "list")
SHORT = ["run", "regulation", "--duration", "0.04"]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_prints_each_default_once_and_no_install_path(command, capsys):
    try:
        code = main([command, "--help"])
    except SystemExit as done:
        code = done.code
    assert code == 0
    text = capsys.readouterr().out
    assert "(default: None)" not in text and "site-packages" not in text
    flat = re.sub(r"\s+", " ", text)
    for option in re.split(r" (?=--[a-z])", flat):
        assert option.count("(default") <= 1, option


def test_a_run_owns_its_folder_and_says_what_it_replaced(tmp_path, capsys):
    out = tmp_path / "out"
    main([*SHORT, "--out", str(out)])
    assert (out / "regulation.rrd").exists()
    capsys.readouterr()
    main([*SHORT, "--out", str(out), "--no-record"])
    err = capsys.readouterr().err
    assert not (out / "regulation.rrd").exists()  # not the earlier run's recording beside this run's CSV
    assert "removed regulation.rrd" in err and "replacing regulation.csv, regulation.json" in err
    assert sorted(p.name for p in out.iterdir()) == ["regulation.csv", "regulation.json"]


def test_an_exported_chains_run_does_not_overwrite_the_python_runs_folder():
    assert run_cli.default_out("regulation") == Path("runs/regulation")
    assert run_cli.default_out("regulation", "pil") == Path("runs/regulation-pil")
    assert run_cli.default_out("regulation", "sil") == Path("runs/regulation-sil")


def test_a_signal_after_the_last_tick_leaves_the_runs_own_verdict(tmp_path, monkeypatch, capsys):
    real = runner.run_scenario

    def then_sigint(*args, **kwargs):
        res = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)  # the handler the run installed sets its stop flag
        return res

    monkeypatch.setattr(runner, "run_scenario", then_sigint)
    code = main([*SHORT, "--out", str(tmp_path), "--no-record", "--duration", "60"])
    summary = json.loads((tmp_path / "regulation.json").read_text())
    assert summary["complete"] is True
    assert code == (0 if summary["status"] == "passed" else 1)
    assert "SIGINT came after the last tick; regulation is complete" in capsys.readouterr().err


def test_a_replay_says_that_an_open_loop_rig_drifts(tmp_path, capsys):
    head = "t_s,phi_deg,theta_deg,psi_deg,p_dps,q_dps,r_dps,omega1_rpm,omega2_rpm,omega3_rpm,omega4_rpm"
    rows = [f"{k * 0.02:.2f},0,0,0,0,0,0,2000,2000,2000,2000" for k in range(20)]
    (tmp_path / "log.csv").write_text("\n".join([head, *rows]) + "\n")
    main(["replay", str(tmp_path / "log.csv"), "--out", str(tmp_path / "out"), "--no-record"])
    out = capsys.readouterr().out
    assert "open loop: nothing holds the attitude" in out and f"quad3dof compare {tmp_path / 'log.csv'}" in out


def test_the_quickstart_activates_the_venv_before_bare_commands_and_installs_once():
    text = (REPO / "README.md").read_text()
    block = text.split("## Quickstart", 1)[1].split("```sh", 1)[1].split("```", 1)[0].strip().splitlines()
    activated = False
    for line in block:
        activated |= "activate" in line
        if line.split()[0] in ("quad3dof", "rerun", "python"):
            assert activated, line
    assert sum("pip install" in line for line in block) == 1 and "rerun-sdk" not in "\n".join(block)
    ci = (REPO / ".ci" / "run").read_text()
    assert block[0] in ci.splitlines()  # CI runs the README's test command, as written


@pytest.mark.skipif(shutil.which("git") is None or not (REPO / ".git").exists(), reason="needs a git checkout")
@pytest.mark.parametrize("path", ["fw/quad3dof.ino", "runs/regulation/regulation.rrd"])
def test_git_ignores_what_the_docs_examples_write(path):
    assert subprocess.run(["git", "check-ignore", "-q", path], cwd=REPO).returncode == 0, path


def test_gains_reads_no_identification_without_a_rig_file():
    code = ("import sys; from quad3dof.cli import main; main(['gains', '--controller', 'lqir-dg']); "
            "print('IDENT', any(m.startswith('quad3dof.identification') for m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "IDENT False" in proc.stdout


def test_the_shared_data_folder_is_named_by_an_environment_variable(tmp_path, monkeypatch):
    from quad3dof.cli import identify as identify_cli
    from quad3dof.core import paths
    from quad3dof.core.errors import InputError

    (tmp_path / "rig-data").mkdir()
    (tmp_path / "rig-data" / "manifest.toml").write_text("")
    monkeypatch.setenv(paths.SHARED_ENV, str(tmp_path))
    assert paths.shared_folder() == tmp_path
    assert identify_cli._default_manifest(None) == tmp_path / "rig-data" / "manifest.toml"
    monkeypatch.setenv(paths.SHARED_ENV, str(tmp_path / "nowhere"))
    with pytest.raises(InputError, match="QUAD3DOF_SHARED names the shared data folder"):
        identify_cli._default_manifest(None)
    monkeypatch.delenv(paths.SHARED_ENV)
    assert paths.shared_folder(REPO) == REPO.parent.resolve() / "shared"


def test_a_reader_that_goes_away_is_no_traceback():
    """`quad3dof list | head -1` with unbuffered output: the closed pipe ends the command quietly."""
    probe = ("import os, subprocess, sys; r, w = os.pipe(); os.close(r); "
             "p = subprocess.run([sys.executable, '-m', 'quad3dof', 'list'], stdout=w, stderr=subprocess.PIPE, "
             "text=True, env={**os.environ, 'PYTHONUNBUFFERED': '1'}); print(p.returncode); print(p.stderr)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60).stdout
    assert "Traceback" not in out and "BrokenPipeError" not in out, out
    assert out.splitlines()[0] == "1", out


@pytest.mark.skipif(not (REPO.parent / "shared" / "logs" / "sample").is_dir(), reason="needs ../shared/logs/sample")
def test_a_compare_owns_its_folder(tmp_path, capsys):
    sample = REPO.parent / "shared" / "logs" / "sample"
    out = tmp_path / "cmp"
    main(["compare", str(sample / "I_roll.csv"), "--out", str(out)])
    assert (out / "png" / "I_roll.png").exists() and (out / "compare.rrd").exists()
    capsys.readouterr()
    main(["compare", str(sample / "I_pitch.csv"), "--out", str(out), "--no-record"])
    captured = capsys.readouterr()
    assert sorted(p.name for p in (out / "png").iterdir()) == ["I_pitch.png"] and not (out / "compare.rrd").exists()
    assert "held an earlier compare: removed 2 file(s)" in captured.err and f"-> {out}/" in captured.out
    assert "pitch" in json.loads((out / "compare.json").read_text())["png"][str(sample / "I_pitch.csv")]


def test_convert_names_what_is_missing(tmp_path, capsys):
    (tmp_path / "x.mat").write_bytes(b"")
    assert main(["convert", str(tmp_path / "x.mat")]) == 2  # refused before the file is read
    assert "found 'no --out'" in capsys.readouterr().err
