"""Where the shared rig data lives: the folder that holds `rig-data/` (the rig's logs and their
manifest) and `logs/sample/`.  `$QUAD3DOF_SHARED` names it; without it, `shared/` beside the
checkout (the layout the project is developed in: ../shared from the repository root), or
beside the working folder when quad3dof is installed rather than checked out."""

from __future__ import annotations

import os
from pathlib import Path

#: the environment variable that names the shared data folder
SHARED_ENV = "QUAD3DOF_SHARED"


def _checkout() -> Path | None:
    """The repository this package runs from (an editable install), or None (installed)."""
    root = Path(__file__).resolve().parent.parent
    return root if (root / "pyproject.toml").is_file() else None


def shared_folder(checkout: Path | None = None) -> Path:
    """$QUAD3DOF_SHARED, else `shared/` beside `checkout` (default: the package's own checkout,
    or the working folder when installed).  It may not exist."""
    named = os.environ.get(SHARED_ENV)
    if named:
        return Path(named).expanduser()
    root = checkout if checkout is not None else _checkout()
    return (root if root is not None else Path.cwd()).resolve().parent / "shared"


def shared_manifest(checkout: Path | None = None) -> Path:
    """The shared rig's manifest: `rig-data/manifest.toml` in `shared_folder(checkout)`."""
    return shared_folder(checkout) / "rig-data" / "manifest.toml"
