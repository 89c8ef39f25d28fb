"""Parameter files: the result of `quad3dof identify` (TOML), loaded back as model values.

A file holds `[values]` (every model value: Gamma G1..G11, extras, b, d, d_cg) and
`[parameters.NAME]` tables for the fitted ones.  A hand-written file may hold just
`[values]` (or top-level `G3 = ...` keys).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from quad3dof.identification import model as im
from quad3dof.twin.errors import InputError
from quad3dof.twin.gamma import GAMMA_NAMES, Gamma

KNOWN = set(GAMMA_NAMES) | {n for g in im.EXTRA_GROUPS.values() for n in g} | {"b", "d", "d_cg"}


def load(path: Path | str, base: dict[str, float]) -> dict[str, float]:
    """Values from a parameter file over `base`; unknown names and non-numbers are InputError."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), "a readable parameter TOML file", type(exc).__name__) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), "valid TOML", str(exc)) from None
    table = doc.get("values", {k: v for k, v in doc.items() if not isinstance(v, dict)})
    out = dict(base)
    for k, v in table.items():
        if k not in KNOWN:
            raise InputError(f"{path}: values.{k}", f"a model value ({', '.join(sorted(KNOWN))})", "unknown name")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{path}: values.{k}", "a finite number", v)
        out[k] = float(v)
    try:
        Gamma(**{n: out[n] for n in GAMMA_NAMES})
    except ValueError as exc:
        raise InputError(str(path), "a valid Gamma set", str(exc)) from None
    return out


def constants(values: dict[str, float]) -> im.Constants:
    """b, d, d_cg of a value set."""
    return im.Constants(b=values.get("b", im.Constants.b), d=values.get("d", im.Constants.d),
                        d_cg=values.get("d_cg", im.Constants.d_cg))
