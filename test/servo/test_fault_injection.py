"""Every injected fault is detected, reported, stops all axes and blocks motion until reset."""

import dataclasses
from dataclasses import dataclass, field
import re
import time
from typing import Dict, FrozenSet, List, Optional, Type

import can
from can.interfaces.virtual import VirtualBus
import pytest

from ppm_driver.fake_drives import FakeDriveSet, FaultKind
from ppm_driver.servo import (BusError, DriveError, DriveFaultError, DriveSystem,
                              DriveTimeoutError, FaultCause, ServoConfig, ServoError, State)
from support.can_capture import wait_until
from .vcan_scenarios import NODE_IDS, TEST_TIME_SCALE


#: Longest wait for detection, reaction and recovery in these tests [s].
WAIT_S = 3.0 * TEST_TIME_SCALE


@dataclass(frozen=True)
class FaultCase:
    """One injection: which fault, where, what the driver must report."""

    kind: FaultKind
    node_id: int
    error_type: Type[ServoError]
    words: str                      # in the reported message (lower case)
    causes: FrozenSet[FaultCause]   # what status() says of the faulty drive (or the bus)
    options: Dict[str, object] = field(default_factory=dict)
    lasting: bool = False           # must be cleared in the fake before a reset can work


CASES = [
    FaultCase(FaultKind.FOLLOWING_ERROR, 1, DriveFaultError, 'following error',
              frozenset({FaultCause.FOLLOWING_ERROR})),
    FaultCase(FaultKind.EMCY_FAULT, 2, DriveFaultError, 'emcy 0x3210',
              frozenset({FaultCause.DRIVE_FAULT}), {'code': 0x3210}),
    FaultCase(FaultKind.HEARTBEAT_STOP, 3, DriveFaultError, 'heartbeat lost',
              frozenset({FaultCause.HEARTBEAT_LOST}), lasting=True),
    FaultCase(FaultKind.REFUSE_ENABLE, 2, DriveTimeoutError, 'operation enabled',
              frozenset({FaultCause.ENABLE_FAILED}), lasting=True),
    FaultCase(FaultKind.SILENT, 1, DriveFaultError, 'heartbeat lost',
              frozenset({FaultCause.HEARTBEAT_LOST, FaultCause.PDO_TIMEOUT}), lasting=True),
    FaultCase(FaultKind.BUS_ERROR, 3, BusError, 'bus-off', frozenset({FaultCause.BUS_OFF}),
              {'duration': 0.3}),
]
#: A Python call in a message ("call reset_fault()"): the servo layer says it in words.
FUNCTION_CALL = re.compile(r'\w\(\)')


def enabled_states(system: DriveSystem) -> List[str]:
    """Return the axes that are in OPERATION ENABLED."""
    return [a.name for a in system.status().axes if a.state == State.OPERATION_ENABLED.value]


def reset_when_possible(system: DriveSystem, timeout: float) -> Optional[ServoError]:
    """Call reset_fault until it succeeds (a cause may take a moment to go); return last error."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            system.reset_fault()
            return None
        except ServoError as exc:
            if time.monotonic() > deadline:
                return exc
            time.sleep(0.1)


@pytest.mark.parametrize('case', CASES, ids=[case.kind.value for case in CASES])
def test_injected_fault_stops_everything_until_reset(system: DriveSystem, fakes: FakeDriveSet,
                                                     case: FaultCase) -> None:
    """Detected, reported to listeners, all axes stopped, motion refused, explicit reset."""
    reported: List[ServoError] = []
    system.add_fault_listener(reported.append)
    if case.kind is FaultKind.REFUSE_ENABLE:
        fakes.inject_fault(case.node_id, case.kind)
        with pytest.raises(DriveTimeoutError) as raised:
            system.enable(timeout=1.0)
        assert raised.value.node_id == case.node_id
    else:
        system.enable()
        fakes.inject_fault(case.node_id, case.kind, **case.options)
    # Detected and reported (listeners are called from the supervisor thread).
    assert wait_until(lambda: any(isinstance(e, case.error_type) for e in reported), WAIT_S)
    first = next(e for e in reported if isinstance(e, case.error_type))
    assert case.words in str(first).lower()
    if case.error_type is not BusError:
        assert first.node_id == case.node_id
    # Every axis stopped (quick stop), not only the faulty one.
    assert wait_until(lambda: not enabled_states(system), WAIT_S), enabled_states(system)
    # The status says why: the faulty drive (or the bus: every drive) and "stopped" for the
    # healthy ones.
    causes = [a.fault_cause for a in system.status().axes]
    if case.error_type is BusError:
        assert set(causes) <= case.causes, causes
    else:
        assert causes[case.node_id - 1] in case.causes, causes
        assert [c for i, c in enumerate(causes) if i != case.node_id - 1] \
            == [FaultCause.STOPPED] * 2
    # Motion refused, the message says what to do in words.
    with pytest.raises((DriveFaultError, BusError)):
        system.send_setpoints([0.0, 0.0, 0.0])
    with pytest.raises((DriveFaultError, BusError)) as refused:
        system.enable()
    assert 'reset the fault' in str(refused.value)
    assert not FUNCTION_CALL.search(str(refused.value)), str(refused.value)
    # The cause goes away; motion still does not resume on its own.
    if case.lasting:
        fakes[case.node_id].clear_fault(case.kind)
    time.sleep(0.5 * TEST_TIME_SCALE)
    assert system.faulted and not enabled_states(system)
    with pytest.raises((DriveFaultError, BusError)):
        system.send_setpoints(system.actual_positions())
    # Explicit reset, then explicit enable.
    assert reset_when_possible(system, WAIT_S) is None
    assert [a.state for a in system.status().axes] == [State.SWITCHED_ON.value] * 3
    assert not system.faulted
    system.enable()
    system.send_setpoints(system.actual_positions())
    assert enabled_states(system) == ['y1', 'y2', 'y3']


def test_emcy_is_decoded_in_status(enabled: DriveSystem, fakes: FakeDriveSet) -> None:
    """The EMCY code is carried by the error and described in the status."""
    fakes.inject_fault(2, FaultKind.EMCY_FAULT, code=0x2310)
    assert wait_until(lambda: enabled.status().axes[1].last_emcy is not None, WAIT_S)
    axis = enabled.status().axes[1]
    assert axis.last_emcy_code == 0x2310 and 'over-current' in axis.last_emcy
    assert any(getattr(f, 'emcy_code', None) == 0x2310 for f in enabled.faults())


def test_silent_drive_blocks_reset(enabled: DriveSystem, fakes: FakeDriveSet) -> None:
    """While a drive stays silent reset_fault refuses, naming it."""
    fakes.inject_fault(3, FaultKind.SILENT)
    assert wait_until(lambda: enabled.faulted, WAIT_S)
    assert wait_until(lambda: not enabled.status().axes[2].heartbeat_ok, WAIT_S)
    with pytest.raises(DriveFaultError, match='y3') as raised:
        enabled.reset_fault()
    assert raised.value.node_id == 3


class FlakyBus(VirtualBus):
    """A virtual bus whose sending or receiving can be broken (bus-off, interface gone)."""

    broken = False
    receive_broken = False

    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        """Send, or fail as a bus-off controller does."""
        if self.broken:
            raise can.CanOperationError('Transmit buffer full (simulated bus-off)')
        super().send(msg, timeout)

    def _recv_internal(self, timeout: Optional[float]) -> tuple:
        if self.receive_broken:
            raise can.CanOperationError('Network is down (simulated)')
        return super()._recv_internal(timeout)


# By design the receive thread ends on the error (the supervisor then reports it and, for a
# bus it opened itself, reopens it); pytest would flag the thread's exception.
@pytest.mark.filterwarnings('ignore::pytest.PytestUnhandledThreadExceptionWarning')
def test_lost_interface_is_a_bus_fault(channel: str, config: ServoConfig,
                                       fakes: FakeDriveSet) -> None:
    """The receive side failing (interface removed) latches a BusError and stops all axes."""
    bus = FlakyBus(channel=channel)
    try:
        with DriveSystem(config, bus=bus) as system:
            system.configure()
            system.enable()
            bus.receive_broken = True
            assert wait_until(lambda: any(isinstance(f, BusError) and 'receive' in str(f)
                                          for f in system.faults()), WAIT_S)
            assert not system.status().bus_ok
            with pytest.raises(BusError):
                system.send_setpoints(system.actual_positions())
    finally:
        bus.shutdown()


def test_send_failure_is_a_bus_fault_recovered_without_restart(
        channel: str, config: ServoConfig, fakes: FakeDriveSet) -> None:
    """Failing sends latch a BusError and stop; after the bus recovers, reset and go on."""
    bus = FlakyBus(channel=channel)
    try:
        with DriveSystem(config, bus=bus) as system:
            system.configure()
            system.enable()
            bus.broken = True
            assert wait_until(lambda: system.faulted, WAIT_S)
            assert isinstance(system.faults()[0], BusError)
            assert not system.status().bus_ok
            with pytest.raises(BusError):
                system.reset_fault()
            bus.broken = False
            assert wait_until(lambda: system.status().bus_ok, WAIT_S)
            assert reset_when_possible(system, WAIT_S) is None
            system.enable()
            assert enabled_states(system) == ['y1', 'y2', 'y3']
    finally:
        bus.shutdown()


def test_fault_listener_sees_each_fault_once(enabled: DriveSystem, fakes: FakeDriveSet) -> None:
    """A lasting cause is reported once, not once per cycle."""
    reported: List[ServoError] = []
    enabled.add_fault_listener(reported.append)
    fakes.inject_fault(1, FaultKind.HEARTBEAT_STOP)
    assert wait_until(lambda: reported, WAIT_S)
    time.sleep(1.0)
    heartbeat_faults = [e for e in reported if 'heartbeat lost' in str(e)]
    assert len(heartbeat_faults) == 1 and heartbeat_faults[0].node_id == 1
    assert all(getattr(e, 'node_id', None) in (None,) + NODE_IDS for e in reported)


def test_emcy_warning_is_reported_not_latched(enabled: DriveSystem, fakes: FakeDriveSet) -> None:
    """EMCY 0x8120 (error passive) while the drive stays operational: a warning, no stop."""
    fakes.inject_fault(1, FaultKind.EMCY_WARNING)
    assert wait_until(lambda: enabled.status().axes[0].warning is not None, WAIT_S)
    assert '0x8120' in enabled.status().axes[0].warning
    time.sleep(0.2)
    assert not enabled.faulted and enabled_states(enabled) == ['y1', 'y2', 'y3']
    enabled.send_setpoints(enabled.actual_positions())
    fakes[1].clear_fault(FaultKind.EMCY_WARNING)       # EMCY 0x0000: the warning is gone
    assert wait_until(lambda: enabled.status().axes[0].warning is None, WAIT_S)


def test_listed_emcy_code_latches(channel: str, config: ServoConfig,
                                  fakes: FakeDriveSet) -> None:
    """An EMCY code in latched_emcy_codes is a fault even while the drive stays operational."""
    strict = dataclasses.replace(config, latched_emcy_codes=(0x8120,))
    with DriveSystem(strict) as system:
        system.configure()
        system.enable()
        fakes.inject_fault(2, FaultKind.EMCY_WARNING)
        assert wait_until(lambda: system.faulted, WAIT_S)
        assert system.status().axes[1].fault_cause is FaultCause.EMCY
        assert system.faults()[0].emcy_code == 0x8120


def test_local_control_refuses_enable_and_stops_a_running_cell(
        system: DriveSystem, fakes: FakeDriveSet) -> None:
    """Statusword bit 9 = 0: enable names local control; while enabled it is a fault."""
    fakes.inject_fault(2, FaultKind.LOCAL_CONTROL)
    assert wait_until(lambda: not (system.status().axes[1].statusword or 0) & 0x200, WAIT_S)
    with pytest.raises(DriveError, match='local control'):
        system.enable()
    fakes[2].clear_fault(FaultKind.LOCAL_CONTROL)
    assert reset_when_possible(system, WAIT_S) is None
    system.enable()
    fakes.inject_fault(3, FaultKind.LOCAL_CONTROL)
    assert wait_until(lambda: system.faulted, WAIT_S)
    assert 'local control' in str(system.faults()[0])
    assert system.status().axes[2].fault_cause is FaultCause.STATE_LOST


def test_reset_that_fails_reports_the_error_code(enabled: DriveSystem,
                                                 fakes: FakeDriveSet) -> None:
    """A drive that stays in FAULT: the reset error carries its error code 0x603F."""
    fakes.inject_fault(2, FaultKind.EMCY_FAULT, code=0x4310)
    assert wait_until(lambda: enabled.status().axes[1].state == State.FAULT.value, WAIT_S)
    fakes.inject_fault(2, FaultKind.LOCAL_CONTROL)      # it will not take the fault reset
    with pytest.raises(DriveFaultError, match=r'0x603F = 0x4310 \(drive over-temperature\)') \
            as raised:
        enabled.reset_fault()
    assert raised.value.emcy_code == 0x4310 and raised.value.node_id == 2
    assert enabled.faulted
