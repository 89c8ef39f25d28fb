"""TOML files: reading input with one-line errors (file, what was expected), and writing
results with a TOML library (tomli-w), so that every string is escaped."""

from __future__ import annotations

import tomllib
from pathlib import Path

import tomli_w

from quad3dof.core import outputs
from quad3dof.core.errors import InputError


def read(path: Path | str, what: str) -> dict:
    """Parse a TOML file, raising InputError naming the file when it cannot be read or parsed.

    Args:
        path: the file.
        what: what it should be, for the message (e.g. "a manifest TOML file").
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
        return tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"a readable {what}", type(exc).__name__) from None
    except tomllib.TOMLDecodeError as exc:
        # e.g. a key given twice: "Cannot overwrite a value (at line 3, column 15)"; a file cut
        # short: "... (at end of document)", named by its last line
        msg = str(exc)
        line = (msg.rsplit("(at line ", 1)[1].split(",")[0] if "(at line " in msg
                else f"{max(1, len(text.splitlines()))} (end of file)" if "end of document" in msg else None)
        where = f"{path}: line {line}" if line else str(path)
        raise InputError(where, "valid TOML (every key once, strings quoted)", msg) from None


def _plain(obj):
    """TOML-ready values: numpy scalars and arrays as Python numbers and lists, tuples as lists,
    None dropped (TOML has no null)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy arrays and scalars
        return _plain(obj.tolist())
    return obj


def dumps(doc: dict, title: str | None = None) -> str:
    """A TOML document (strings escaped by tomli-w), with an optional first comment line."""
    text = tomli_w.dumps(_plain(doc))
    return (f"# {title}\n" if title else "") + text


def write(path: Path | str, doc: dict, title: str | None = None) -> None:
    """Write a TOML document atomically (see `dumps`)."""
    outputs.write_text(path, dumps(doc, title))
