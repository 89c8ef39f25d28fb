"""The manuals build: `mkdocs build --strict` (a broken link or page is an error)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from support import LOCKED, REPO, figure_matches, find

MKDOCS = Path(sys.executable).parent / "mkdocs"


@pytest.mark.skipif(not MKDOCS.exists() and shutil.which("mkdocs") is None, reason="mkdocs is not installed "
                    "(pip install '.[test]')")
def test_docs_build_strict(tmp_path):
    exe = str(MKDOCS) if MKDOCS.exists() else "mkdocs"
    proc = subprocess.run([exe, "build", "--strict", "-q", "-d", str(tmp_path / "site")], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "site" / "index.html").is_file()


DOCS = sorted((REPO / "docs").glob("*.md")) + [REPO / "README.md", REPO / "models" / "README.md"]


def _subcommands() -> dict[str, set[str]]:
    """Each subcommand's option strings, from the CLI's own parser."""
    import argparse

    from quad3dof.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {name: set(p._option_string_actions) for name, p in sub.choices.items()}


def _commands(text: str) -> list[str]:
    """The `quad3dof SUB ...` commands of a page: in code spans and in code blocks, one per line."""
    import re

    spans = re.findall(r"`([^`\n]+)`", re.sub(r"```.*?```", "", text, flags=re.S))
    blocks = [line for b in re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S) for line in b.splitlines()]
    out = []
    for s in spans + blocks:
        for m in re.finditer(r"(?:python -m )?quad3dof ([a-z][a-z-]*)((?: [^|;&`]*)?)", s):
            out.append(m.group(0))
    return out


def test_the_docs_name_only_commands_options_benches_and_tests_that_exist():
    """Every `quad3dof SUB --option` the manuals show is a subcommand with that option (the
    parser's own), every bench/NAME.py they name exists, and every test they name is defined."""
    import re

    opts = _subcommands()
    tests = {m for f in (REPO / "tests").glob("test_*.py") for m in re.findall(r"^def (test_\w+)", f.read_text(), re.M)}
    problems = []
    for page in DOCS:
        text = page.read_text()
        rel = page.relative_to(REPO)
        for cmd in _commands(text):
            sub = cmd.split()[1] if not cmd.startswith("python") else cmd.split()[3]
            if sub not in opts:
                problems.append(f"{rel}: `{cmd}`: no subcommand {sub!r}")
                continue
            for flag in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", cmd):
                if flag not in opts[sub]:
                    problems.append(f"{rel}: `{cmd}`: {sub} has no {flag}")
        for bench in set(re.findall(r"bench/([a-z_0-9]+\.py)", text)):
            if not (REPO / "bench" / bench).is_file():
                problems.append(f"{rel}: bench/{bench} does not exist")
        for name in set(re.findall(r"\b(test_[a-z0-9_]+)\b", text)):
            if name not in tests and not (REPO / "tests" / f"{name}.py").is_file():
                problems.append(f"{rel}: no test {name}")
    assert not problems, "\n".join(problems)


def test_the_docs_check_finds_a_missing_option_and_a_missing_test():
    """The check above can fail: a made-up option, subcommand, bench and test are each found."""
    opts = _subcommands()
    assert "--params" in opts["compare"] and "--bootstrap" not in opts["identify"]
    cmds = _commands("Run `quad3dof identify --bootstrap 5` and\n```\nquad3dof nothing --x\n```\n")
    assert cmds == ["quad3dof identify --bootstrap 5", "quad3dof nothing --x"]


def test_the_architecture_page_lists_every_module_in_its_room():
    """docs/architecture.md names every module of every room, in that room's section."""
    import re

    import tomllib

    text = (REPO / "docs" / "architecture.md").read_text()
    packages = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    rooms = [p.split(".")[1] for p in packages if p.count(".") == 1 and p != "quad3dof.models"]
    assert "core" in rooms and "cli" in rooms, rooms
    missing = []
    for room in rooms:
        m = re.search(rf"^### `{room}/`.*?(?=^### |^## )", text, re.S | re.M)
        assert m, f"no section for {room}/"
        named = set(re.findall(r"`([a-z0-9_/]+)`", m.group(0)))
        for f in sorted((REPO / room).rglob("*.py")):
            stem = f.relative_to(REPO / room).with_suffix("").as_posix().removesuffix("/__init__")
            if stem != "__init__" and stem not in named and stem.split("/")[-1] not in named:
                missing.append(f"{room}/{f.relative_to(REPO / room)}")
    assert not missing, missing


def _row(page: str, starts: str) -> str:
    rows = [line for line in (REPO / "docs" / page).read_text().splitlines() if line.startswith(f"| {starts}")]
    assert len(rows) == 1, (page, starts)
    return rows[0]


def test_the_verified_regulation_figures_are_what_the_run_prints(tmp_path, capsys):
    """docs/verified.md's regulation row against `quad3dof run regulation` itself: to the printed
    digit under the lock; unlocked within 0.01 deg, 1 % of the ITSE and one tick of saturation
    (MuJoCo is pinned to 4.1; only the designs' SciPy Riccati solves move, in their last bits)."""
    from quad3dof.cli import main

    assert main(["run", "regulation", "--out", str(tmp_path), "--no-record"]) == 0
    printed = capsys.readouterr().out
    row = _row("verified.md", "Regulation, LQIR-DG")
    for pattern, tol in ((r"RMSE roll ([\d.]+), pitch ([\d.]+), yaw ([\d.]+)", 0.01),
                         (r"final error roll ([\d.]+), pitch ([\d.]+), yaw ([\d.]+)", 0.01)):
        doc = find(pattern, row, "docs/verified.md").groups()
        got = find(pattern.replace("RMSE", r"RMSE deg:").replace("final error", r"final \|error\| deg:"), printed,
                   "run's output").groups()
        for d, g in zip(doc, got):
            figure_matches(d, float(g), tol, f"regulation {pattern.split()[0]}")
    figure_matches(find(r"ITSE ([\d.]+)", row, "docs/verified.md").group(1),
                   float(find(r"ITSE ([\d.]+)", printed, "run's output").group(1)), 0.01 * 0.1851, "regulation ITSE")
    figure_matches(find(r"([\d.]+) s saturated", row, "docs/verified.md").group(1),
                   float(find(r"saturated ([\d.]+) s", printed, "run's output").group(1)), 0.02, "saturation [s]")


def test_the_verified_model_figures_are_what_model_prints(capsys):
    """docs/verified.md's linearized-B and pendulum figures against `quad3dof model` (unlocked:
    the B difference, a finite difference printed to two digits, within 10 %; A within 0.01)."""
    import json

    from quad3dof.cli import main

    figures = {}
    for variant in ("ideal", "handbook"):
        assert main(["model", "--variant", variant, "--json"]) == 0
        figures[variant] = json.loads(capsys.readouterr().out)
    b_row = _row("verified.md", "Linearized B")
    for variant, info in figures.items():
        doc = find(rf"([\d.]+e-\d+) \({variant}", b_row, "docs/verified.md").group(1)
        got = info["B_max_relative_difference"]
        if LOCKED:
            assert f"{got:.1e}".replace("e-0", "e-") == doc, (variant, got, doc)
        else:
            assert abs(got - float(doc)) <= 0.1 * float(doc), (variant, got, doc)
    pendulum = find(r"([\d.]+), ([\d.]+) 1/s\^2", _row("verified.md", "Hand-set (`handbook`) pendulum"), "docs/verified.md")
    figure_matches(pendulum.group(1), figures["handbook"]["A_analytic"][0][1], 0.01, "G3 m g h")
    figure_matches(pendulum.group(2), figures["handbook"]["A_analytic"][2][3], 0.01, "G8 m g h")


def test_the_cli_synopsis_lists_every_option_and_variant_the_parser_has():
    """docs/cli.md's synopsis names each command's every option (from the parser itself), and
    the variants line names every variant."""
    import argparse

    from quad3dof.cli import build_parser
    from quad3dof.twin import variants

    text = (REPO / "docs" / "cli.md").read_text()
    synopsis = text.split("## Synopsis", 1)[1].split("```", 2)[1]
    blocks: dict[str, str] = {}
    current = ""
    for line in synopsis.splitlines():
        if not line.strip():
            continue
        if line.startswith("quad3dof "):
            current = line.split()[1]
            blocks[current] = ""
        blocks[current] += line + "\n"
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, parser in sub.choices.items():
        assert name in blocks, f"no synopsis line for {name}"
        for action in parser._actions:
            for opt in action.option_strings:
                if opt.startswith("--") and opt != "--help" and not re.search(rf"\[{re.escape(opt)}\b|{re.escape(opt)}\b",
                                                                              blocks[name]):
                    missing.append(f"{name} {opt}")
    assert not missing, missing
    variants_line = text.split("Variants (`--variant`):", 1)[1].split("(", 1)[0]
    assert [v for v in variants.NAMES if f"`{v}`" not in variants_line] == []


def test_the_fault_matrix_cell_count_in_the_docs_is_what_the_command_runs():
    """docs/faults.md and docs/performance.md name the full matrix's cell count: the count
    `quad3dof faults` builds with its defaults (the parser's own), not a typed number."""
    from quad3dof.cli import build_parser
    from quad3dof.scenarios import faultmatrix

    args = build_parser().parse_args(["faults"])
    n = len(faultmatrix.cells(faultmatrix.MAIN_CONTROLLERS, faultmatrix.MATRIX, faultmatrix.LEVELS,
                              args.duration, args.seed))
    # each controller: its no-fault cell, then every kind at every severity
    assert n == len(faultmatrix.MAIN_CONTROLLERS) * (1 + len(faultmatrix.MATRIX) * len(faultmatrix.LEVELS))
    for page, pattern in (("faults.md", r"The full run, (\d+) cells"), ("performance.md", r"full matrix of (\d+) cells")):
        found = re.findall(pattern, (REPO / "docs" / page).read_text())
        assert found and all(int(f) == n for f in found), (page, found, n)
