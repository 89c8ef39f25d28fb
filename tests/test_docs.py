"""The manuals build: `mkdocs build --strict` (a broken link or page is an error)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from support import REPO

MKDOCS = Path(sys.executable).parent / "mkdocs"


@pytest.mark.skipif(not MKDOCS.exists() and shutil.which("mkdocs") is None, reason="mkdocs is not installed "
                    "(pip install '.[test]')")
def test_docs_build_strict(tmp_path):
    exe = str(MKDOCS) if MKDOCS.exists() else "mkdocs"
    proc = subprocess.run([exe, "build", "--strict", "-q", "-d", str(tmp_path / "site")], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "site" / "index.html").is_file()
