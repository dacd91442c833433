"""Shared fixtures of the kinematics tests: the shipped geometries."""

import pytest

from ppm_driver.kinematics import Geometry, load_geometry


@pytest.fixture(scope='session')
def paper() -> Geometry:
    """Return Section 4.3's example geometry (Tables 1 and 2)."""
    return load_geometry('paper_example')


@pytest.fixture(scope='session')
def cell() -> Geometry:
    """Return the sorting geometry of Section 6 (Table 3, B3 at l0: b3_height != l1)."""
    return load_geometry('sorting_cell')


@pytest.fixture(scope='session')
def printed() -> Geometry:
    """Return the Table 3 cell with all three rail blocks at l1, as the table is printed."""
    return load_geometry('sorting_cell_as_printed')


#: The shipped geometries: B3 at l1 (paper_example, sorting_cell_as_printed) and below it.
SHIPPED = ('paper_example', 'sorting_cell', 'sorting_cell_as_printed')


@pytest.fixture(scope='session', params=SHIPPED)
def geometry(request) -> Geometry:
    """Return each shipped geometry in turn."""
    return load_geometry(request.param)
