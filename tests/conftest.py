"""Fixtures (helpers live in support.py, importable through pytest's pythonpath)."""

import os

import quad3dof  # noqa: F401  first, so that its one-BLAS-thread default precedes numpy

import pytest

from support import rig


@pytest.fixture(autouse=True, scope="session")
def _working_folder_outside_the_checkout(tmp_path_factory):
    """Tests run in a scratch folder: what they (or MuJoCo, whose warnings append to
    MUJOCO_LOG.TXT in the working folder) write by default never lands in the checkout."""
    before = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("cwd"))
    yield
    os.chdir(before)


@pytest.fixture
def ideal():
    return rig("ideal")


@pytest.fixture
def nominal():
    return rig("nominal")
