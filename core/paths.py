"""Where the shared rig data lives: the folder that holds `rig-data/` (the rig's logs and their
manifest) and `logs/sample/`.  `$QUAD3DOF_SHARED` names it; without it, `shared/` beside the
checkout (the layout the project is developed in: ../shared from the repository root)."""

from __future__ import annotations

import os
from pathlib import Path

#: the environment variable that names the shared data folder
SHARED_ENV = "QUAD3DOF_SHARED"


def shared_folder() -> Path:
    """$QUAD3DOF_SHARED, else `shared/` beside the checkout (it may not exist)."""
    named = os.environ.get(SHARED_ENV)
    if named:
        return Path(named).expanduser()
    return Path(__file__).resolve().parent.parent.parent / "shared"


def shared_manifest() -> Path:
    """The shared rig's manifest: `rig-data/manifest.toml` in `shared_folder()`."""
    return shared_folder() / "rig-data" / "manifest.toml"
