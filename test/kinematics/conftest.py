"""Shared fixtures of the kinematics tests: the two shipped geometries."""

import pytest

from ppm_driver.kinematics import Geometry, load_geometry


@pytest.fixture(scope='session')
def paper() -> Geometry:
    """Return Section 4.3's example geometry (Tables 1 and 2)."""
    return load_geometry('paper_example')


@pytest.fixture(scope='session')
def cell() -> Geometry:
    """Return the sorting geometry of Section 6 (Table 3)."""
    return load_geometry('sorting_cell')


@pytest.fixture(scope='session', params=['paper_example', 'sorting_cell'])
def geometry(request) -> Geometry:
    """Return each shipped geometry in turn."""
    return load_geometry(request.param)
