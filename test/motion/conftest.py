"""Shared fixtures of the motion tests."""

import pytest

from ppm_driver.kinematics import load_geometry


@pytest.fixture(scope='module')
def sorting():
    """Return the sorting cell geometry."""
    return load_geometry('sorting_cell')
