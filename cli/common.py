"""What every command shares: exit codes, the one-line-error parser, argument types that
refuse bad values at once, output-path checks, the software versions of a result, and the
mapping of library fields to the options that set them.

Only the standard library is imported here: `quad3dof --help`, `list`, `--version` and the
refusal of a bad argument must answer without importing numpy, MuJoCo or python-control.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
from importlib import metadata
from pathlib import Path

from quad3dof import __version__
from quad3dof.core.errors import InputError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
#: runs at least this long [s, simulated] say on stderr that they started and how to stop them
LONG_RUN_S = 60.0


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults in --help once: an option whose help names its default, or that has none
    (None, a flag's False), is printed as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default is None or action.default is False:
            return text
        return super()._get_help_string(action) or text


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2; option defaults shown in --help, once."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        # "argument --rate: --rate: expected ..." (argparse's prefix before our own): once is enough
        head, sep, rest = message.partition(": ")
        if sep and head.startswith("argument ") and rest.startswith(head.removeprefix("argument ").split("/")[0] + ":"):
            message = rest
        sys.stderr.write(f"quad3dof: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def finite_float(name: str, low: float | None = None, low_open: bool = True, high: float | None = None):
    """An argparse type: a finite number, optionally > low (>= low when not low_open) and <= high."""
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number, found {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name}: expected a finite number, found {text!r}")
        below = low is not None and (v <= low if low_open else v < low)
        if below or (high is not None and v > high):
            if low is not None and high is not None:
                what = f"a number in {'(' if low_open else '['}{low:g}, {high:g}]"
            elif below:
                what = f"a {'positive ' if low == 0 and low_open else ''}number {'>' if low_open else '>='} {low:g}"
            else:
                what = f"a number <= {high:g}"
            raise argparse.ArgumentTypeError(f"{name}: expected {what}, found {text!r}")
        return v
    return conv


def integer(name: str, low: int = 0):
    """An argparse type: an integer >= low."""
    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected an integer >= {low}, found {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{name}: expected an integer >= {low}, found {text!r}")
        return v
    return conv


def seed(text: str) -> int:
    """An argparse type: a non-negative integer seed."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed: expected a non-negative integer, found {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"--seed: expected a non-negative integer, found {text!r}")
    return v


def existing_file(name: str, what: str):
    """An argparse type: a path to an existing file (refused at once, before any work)."""
    def conv(text: str) -> str:
        p = Path(text)
        if not p.exists():
            raise argparse.ArgumentTypeError(f"{name}: expected {what}, found {text!r} (no such file)")
        if p.is_dir():
            raise argparse.ArgumentTypeError(f"{name}: expected {what}, found {text!r} (a folder)")
        return text
    return conv


def check_out(path, folder: bool, option: str = "--out") -> None:
    """Refuse an output path that cannot be written before any work is done."""
    if path is None:
        return
    p = Path(path)
    if folder and p.exists() and not p.is_dir():
        raise InputError(option, "a folder for the outputs (or a new path)", f"{p} is a file")
    if not folder and p.is_dir():
        raise InputError(option, "a file path for the output", f"{p} is a folder")
    for parent in (p if folder else p.parent, *(p if folder else p.parent).parents):
        if parent.exists():
            if not parent.is_dir():
                raise InputError(option, "a path whose parent folders are folders", f"{parent} is a file")
            break


def versions() -> dict[str, str]:
    """The software that makes a result, from the installed distributions' metadata (importing
    rerun only to read its version cost 0.7-1.8 s of every command)."""
    dists = {"mujoco": "mujoco", "numpy": "numpy", "scipy": "scipy", "numba": "numba", "python-control": "control",
             "rerun-sdk": "rerun-sdk"}
    out = {"quad3dof": __version__, "python": platform.python_version()}
    for key, dist in dists.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = "not installed"
    return out


def versions_md() -> str:
    """A last line for Markdown results: the software that wrote them."""
    return "\n_Made with " + ", ".join(f"{k} {v}" for k, v in sorted(versions().items())) + "._\n"


def as_option(exc: InputError, fields: dict[str, str]) -> InputError:
    """A library error naming a field (e.g. "rate_hz") renamed to the option that set it."""
    head, sep, rest = exc.where.partition(" ")
    if exc.where in fields:
        return InputError(fields[exc.where], exc.expected, exc.found)
    if head in fields and sep:
        return InputError(f"{fields[head]} {rest}", exc.expected, exc.found)
    return exc
