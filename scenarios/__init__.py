"""Scenarios: the shipped TOML scenario and comparison files, their loader and their runs.

`names(kind)` lists the shipped files without importing the simulation (the command line
checks a scenario name before any heavy import).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

SCENARIO_DIR = Path(__file__).resolve().parent
KINDS = ("scenario", "comparison")


def kind_of(path: Path) -> str:
    """The `kind` key of a scenario file ("scenario" when absent or unreadable)."""
    try:
        return str(tomllib.loads(path.read_text(encoding="utf-8")).get("kind", "scenario"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return "scenario"


def names(kind: str | None = None) -> list[str]:
    """Names of the shipped files of a kind ("scenario", "comparison"; None: both)."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml") if kind is None or kind_of(p) == kind)
