"""`quad3dof list`: the shipped scenarios and comparisons, the controllers, the variants and
the fault kinds (from light tables only: it answers at once)."""

from __future__ import annotations

import tomllib

from quad3dof import scenarios
from quad3dof.cli.common import EXIT_OK
from quad3dof.control import registry
from quad3dof.twin import faultkinds, variants


def _description(name: str) -> str:
    """The `description` line of a shipped scenario file (read as TOML, not validated)."""
    try:
        doc = tomllib.loads((scenarios.SCENARIO_DIR / f"{name}.toml").read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return ""
    return str(doc.get("description", ""))


def list_all(args) -> int:
    """Print what can be named on the command line."""
    del args
    print("scenarios:")
    for name in scenarios.names("scenario"):
        print(f"  {name:16s} {_description(name)}")
    print("comparisons:")
    for name in scenarios.names("comparison"):
        print(f"  {name:16s} {_description(name)}")
    print("controllers:")
    for c in registry.CONTROLLERS:
        tags = ", ".join(t for t, on in (("tunable", c.tunable), ("fast model", c.fast)) if on)
        print(f"  {c.name:16s} {c.description}" + (f" [{tags}]" if tags else ""))
    print("variants:")
    for v in variants.VARIANTS:
        print(f"  {v.name:16s} {v.description}")
    print("fault kinds (severity):")
    for name, info in faultkinds.KINDS.items():
        print(f"  {name:18s} {info.severity}")
    return EXIT_OK
