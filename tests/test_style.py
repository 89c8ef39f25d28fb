"""Lint, type check and function length: `ruff check .` and `mypy` from the repository root, as the pre-commit
hooks run them (configuration in pyproject.toml).  The tools come with the `test` extra
(pip install -e '.[test]'); without them the tests skip."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _tool(name: str) -> str:
    exe = BIN / name  # the environment's own tool, not whatever else is on PATH
    if not exe.exists():
        pytest.skip(f"{name} is not installed next to {sys.executable} (pip install '.[test]')")
    return str(exe)


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)


def test_ruff_check_passes():
    res = _run([_tool("ruff"), "check", "."])
    assert res.returncode == 0, res.stdout + res.stderr


def test_mypy_passes():
    res = _run([_tool("mypy")])
    assert res.returncode == 0, res.stdout + res.stderr


#: the longest function the identification room keeps [lines, with its docstring]
MAX_FUNCTION_LINES = 80


def test_no_identification_function_is_longer_than_80_lines():
    """One job per function in identification/ (a longer one is split into named steps)."""
    import ast

    long = []
    for path in sorted((ROOT / "identification").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.name}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, long
