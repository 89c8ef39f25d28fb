"""The rooms' layers point one way: core < twin < control < scenarios, embedded < identification, tuning < cli.

Every import of a quad3dof module in the package's files is read with `ast` (top-level and
inside functions alike); a module may import its own room and the rooms below it only.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RANK = {"core": -1, "twin": 0, "control": 1, "scenarios": 2, "embedded": 2, "identification": 3, "tuning": 3, "cli": 4}


def _imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("quad3dof"):
            parts = node.module.split(".")
            if len(parts) == 1:  # from quad3dof import scenarios, cli, ...
                out += [(node.lineno, a.name) for a in node.names]
            else:
                out.append((node.lineno, parts[1]))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[1]) for a in node.names
                    if a.name.startswith("quad3dof.") and len(a.name.split(".")) > 1]
    return out


def test_no_upward_import():
    upward = []
    for room, rank in RANK.items():
        for path in sorted((ROOT / room).rglob("*.py")):
            for line, target in _imports(path):
                if target in RANK and RANK[target] > rank or (RANK.get(target) == rank and target != room):
                    upward.append(f"{path.relative_to(ROOT)}:{line} imports quad3dof.{target} ({room} < {target})")
    assert not upward, "\n".join(upward)


def test_the_walk_sees_imports():
    """The checker itself: it finds the imports of a module that has some (it cannot pass by seeing none)."""
    found = {t for _, t in _imports(ROOT / "cli" / "run.py")}
    assert {"scenarios", "identification", "tuning", "twin"} <= found
