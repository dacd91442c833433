"""What the master keeps per drive, without a bus: the targets a TPDO may answer, the status."""

import canopen
import pytest

from ppm_driver.servo import FaultCause, load_servo_config
from ppm_driver.servo.cycle.table import CycleTable, RING_CYCLES, table_size
from ppm_driver.cia402.pdo import pdo_packer
from ppm_driver.servo.drive.axis import AxisDrive, Phase

CONFIG = load_servo_config('servo_sim')


def drive(table: CycleTable = None) -> AxisDrive:
    """Return the master's view of drive y1 (no network), on slot 0 of ``table``."""
    eds = str(CONFIG.eds_path())
    axis = AxisDrive(CONFIG.axes[0], CONFIG, canopen.RemoteNode(1, eds), eds)
    if table is not None:
        axis.attach_cycle(table, 0)
    return axis


def new_table() -> CycleTable:
    """Return a table for three drives in local memory."""
    return CycleTable(bytearray(table_size(3)), 3)


def record(table: CycleTable, number: int, sync_time: float, target: int) -> None:
    """Record SYNC ``number`` as the cycle does: targets first, then the count."""
    table.record_sync(number, sync_time, [target, None, None])
    table.set_counters(number, 0, 0, 0.0)


def test_targets_a_tpdo_answers() -> None:
    """By its SYNC: the target applied at the last SYNC before the TPDO, and the one before."""
    table = new_table()
    axis = drive(table)
    for cycle in range(5):
        record(table, cycle + 1, 10.0 + cycle, 100 * cycle)
    assert axis.targets_at(12.5, lag_cycles=1) == (100, 200)
    assert axis.targets_at(12.5, lag_cycles=0) == (200,)
    assert axis.targets_at(12.0, lag_cycles=0) == (200,)      # stamped with its SYNC's time
    assert axis.targets_at(10.2, lag_cycles=1) == (0,)
    assert axis.targets_at(None, lag_cycles=1) == (0, 100, 200, 300, 400)   # clock unknown
    assert axis.targets_at(1.0, lag_cycles=1) == (0, 100, 200, 300, 400)    # before them all


def test_target_history_is_bounded_and_forgotten_on_hold() -> None:
    """The ring keeps the last RING_CYCLES SYNCs; holding the position forgets them all."""
    table = new_table()
    axis = drive(table)
    for cycle in range(1, 3 * RING_CYCLES + 1):
        record(table, cycle, float(cycle), cycle)
    kept = axis.targets_at(None, lag_cycles=1)
    assert kept == tuple(range(2 * RING_CYCLES + 1, 3 * RING_CYCLES + 1))
    # A TPDO answering a SYNC the ring has dropped (processed that late) is not judged.
    assert axis.targets_at(float(2 * RING_CYCLES), lag_cycles=1) == ()
    assert axis.targets_at(float(2 * RING_CYCLES + 1), lag_cycles=1) == (2 * RING_CYCLES + 1,)
    axis.hold_position()
    assert axis.targets_at(None, lag_cycles=1) == ()
    record(table, 3 * RING_CYCLES + 1, 1e6, 7)
    assert axis.targets_at(None, lag_cycles=1) == (7,)


@pytest.mark.parametrize('packed', [True, False])
def test_rpdo1_is_in_the_slot_only_while_exchanging(packed: bool) -> None:
    """RPDO1 goes into the slot while the drive exchanges PDOs, packed as canopen would."""
    table = new_table()
    axis = drive(table)
    rpdo = axis.node.rpdo[1]
    rpdo.clear()
    rpdo.add_variable(0x6040)
    rpdo.add_variable(0x607A)
    rpdo.cob_id = 0x201
    axis.rpdo1_packer = pdo_packer(rpdo) if packed else None
    axis.controlword, axis.target_counts = 0x0F, -1234
    assert table.read_slot(0) is None                    # absent: nothing sent
    axis.phase = Phase.READY
    cob_id, data, target, _, offset = table.read_slot(0)
    assert (cob_id, target, offset) == (0x201, -1234, 2 if packed else -1)
    assert data == (0x0F).to_bytes(2, 'little') + (-1234).to_bytes(4, 'little', signed=True)
    axis.target_counts = 55
    assert table.read_slot(0)[2] == 55
    axis.phase = Phase.ABSENT
    assert table.read_slot(0) is None


def test_status_snapshot() -> None:
    """The status carries the cause given and the drive's warning."""
    axis = drive()
    axis.warning = 'EMCY 0x8120 (CAN in error passive mode), error register 0x11'
    status = axis.status(FaultCause.STOPPED)
    assert (status.name, status.node_id, status.phase) == ('y1', 1, 'absent')
    assert status.fault_cause is FaultCause.STOPPED and '0x8120' in status.warning
    assert status.position is None and status.velocity is None
