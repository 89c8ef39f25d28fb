"""Reading TOML input files with one-line errors (file, what was expected)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from quad3dof.twin.errors import InputError


def read(path: Path | str, what: str) -> dict:
    """Parse a TOML file, raising InputError naming the file when it cannot be read or parsed.

    Args:
        path: the file.
        what: what it should be, for the message (e.g. "a manifest TOML file").
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"a readable {what}", type(exc).__name__) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), "valid TOML", str(exc)) from None
