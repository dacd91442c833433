"""The fault latch: each fault once, the cause per axis, the refusal message."""

from ppm_driver.servo import BusError, DriveFaultError, FaultCause
from ppm_driver.servo.supervision.latch import FaultLatch


def test_cause_per_axis() -> None:
    """The faulty drive gets its cause, the others STOPPED; a bus fault concerns everyone."""
    latch = FaultLatch()
    assert latch.cause_for(1) is None
    assert latch.latch(DriveFaultError('y3: heartbeat lost', node_id=3), ('heartbeat', 3),
                       FaultCause.HEARTBEAT_LOST, 3)
    assert not latch.latch(DriveFaultError('again', node_id=3), ('heartbeat', 3),
                           FaultCause.HEARTBEAT_LOST, 3)
    assert len(latch) == 1
    assert [latch.cause_for(n) for n in (1, 2, 3)] == [FaultCause.STOPPED, FaultCause.STOPPED,
                                                       FaultCause.HEARTBEAT_LOST]
    latch.latch(BusError('CAN bus error: bus-off'), ('bus-frame',), FaultCause.BUS_OFF)
    assert [latch.cause_for(n) for n in (1, 2, 3)] == [FaultCause.BUS_OFF, FaultCause.BUS_OFF,
                                                       FaultCause.HEARTBEAT_LOST]
    assert FaultCause.BUS_OFF.concerns_every_axis
    assert not FaultCause.HEARTBEAT_LOST.concerns_every_axis
    latch.clear()
    assert not latch and latch.cause_for(3) is None


def test_refusal_keeps_the_type_and_says_what_to_do() -> None:
    """The refusal is of the first fault's kind and names no Python function."""
    latch = FaultLatch()
    latch.latch(DriveFaultError('y2: EMCY', node_id=2, axis='y2', emcy_code=0x2310), ('e', 2),
                FaultCause.DRIVE_FAULT, 2)
    error = latch.refusal('enable')
    assert isinstance(error, DriveFaultError) and error.emcy_code == 0x2310
    assert str(error) == 'cannot enable: faulted (y2: EMCY); reset the fault, then enable'
    bus = FaultLatch()
    bus.latch(BusError('bus-off'), ('b',), FaultCause.BUS_OFF)
    assert isinstance(bus.refusal('move'), BusError)
