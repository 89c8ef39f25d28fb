"""Fixtures (helpers live in support.py, importable through pytest's pythonpath)."""

import quad3dof  # noqa: F401  first, so that its one-BLAS-thread default precedes numpy

import pytest

from support import rig


@pytest.fixture
def ideal():
    return rig("ideal")


@pytest.fixture
def nominal():
    return rig("nominal")
