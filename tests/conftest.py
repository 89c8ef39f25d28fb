"""Fixtures (helpers live in support.py, importable through pytest's pythonpath)."""

import pytest

from support import rig


@pytest.fixture
def ideal():
    return rig("ideal")


@pytest.fixture
def nominal():
    return rig("nominal")
