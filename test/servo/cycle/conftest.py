"""Fixtures of the cycle tests: a one-drive cycle table."""

import pytest

from ppm_driver.servo.cycle.table import CycleTable, table_size
from .frames import COB_RPDO1, rpdo1


@pytest.fixture
def table() -> CycleTable:
    """Return a table for one drive, running, with an immediate target 100 (generation 1)."""
    table = CycleTable(bytearray(table_size(1)), 1)
    table.write_slot(0, COB_RPDO1, rpdo1(100), 100, 1, 2, True)
    table.set_running(True)
    return table
