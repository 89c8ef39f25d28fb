"""Test support: paths and compiled variants cached per session (compiling costs ~50 ms)."""

from __future__ import annotations

import functools
from pathlib import Path

from quad3dof.twin import model

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"


@functools.cache
def rig(variant: str = "nominal", free: tuple[str, ...] | None = None):
    return model.build(variant, free=free)

import pytest  # noqa: E402

#: tests that read ../shared (the rig's logs, the sample logs) skip with this reason without it
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"needs {SHARED} (rig-data, logs/sample)")
