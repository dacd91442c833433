"""What the master keeps per drive, without a bus: the targets a TPDO may answer, the status."""

import canopen

from ppm_driver.servo import FaultCause, load_servo_config
from ppm_driver.servo.drive import AxisDrive, SENT_TARGET_HISTORY

CONFIG = load_servo_config('servo_sim')


def drive() -> AxisDrive:
    """Return the master's view of drive y1 (no network)."""
    eds = str(CONFIG.eds_path())
    return AxisDrive(CONFIG.axes[0], CONFIG, canopen.RemoteNode(1, eds), eds)


def test_targets_a_tpdo_answers() -> None:
    """By reception time: the target of the SYNC before it and of the one before that."""
    axis = drive()
    for cycle in range(5):
        axis.record_target(10.0 + cycle, 100 * cycle)
    assert axis.targets_at(12.5, lag_cycles=1) == (100, 200)
    assert axis.targets_at(12.5, lag_cycles=0) == (200,)
    assert axis.targets_at(10.2, lag_cycles=1) == (0,)
    assert axis.targets_at(None, lag_cycles=1) == (0, 100, 200, 300, 400)   # clock unknown
    assert axis.targets_at(1.0, lag_cycles=1) == (0, 100, 200, 300, 400)    # before them all


def test_target_history_is_bounded_and_immutable() -> None:
    """The history keeps the last cycles in a tuple (readers on other threads take it whole)."""
    axis = drive()
    for cycle in range(3 * SENT_TARGET_HISTORY):
        axis.record_target(float(cycle), cycle)
    assert isinstance(axis.sent_targets, tuple)
    assert len(axis.sent_targets) == SENT_TARGET_HISTORY
    assert axis.sent_targets[-1] == (3.0 * SENT_TARGET_HISTORY - 1, 3 * SENT_TARGET_HISTORY - 1)
    axis.hold_position()
    assert axis.sent_targets == ()


def test_status_snapshot() -> None:
    """The status carries the cause given and the drive's warning."""
    axis = drive()
    axis.warning = 'EMCY 0x8120 (CAN in error passive mode), error register 0x11'
    status = axis.status(FaultCause.STOPPED)
    assert (status.name, status.node_id, status.phase) == ('y1', 1, 'absent')
    assert status.fault_cause is FaultCause.STOPPED and '0x8120' in status.warning
    assert status.position is None and status.velocity is None
