"""No thread of the servo layer dies from an exception.

An exception is injected into each thread's work: the SYNC cycle, the CAN receive callbacks,
the supervisor, the event dispatcher (a fault listener), the late bring-up worker and the
configuration threads.  Each time the thread goes on, the exception surfaces as a latched
fault or a ServoError naming where it happened, and after the cause is gone the drives reset
and enable again.
"""

import threading
import time
from typing import Callable, List

import pytest

from ppm_driver.fake_drives import FakeDriveSet, FaultKind
from ppm_driver.servo import (DriveError, DriveSystem, FaultCause, ServoConfig, ServoError,
                              State)
from ppm_driver.servo.cycle import in_thread
from ppm_driver.servo.drive import axis, configure
from ppm_driver.servo.supervision import callbacks, supervisor
from ppm_driver.cia402.emcy import EMCY_HEARTBEAT_ERROR
from support.can_capture import wait_until
from .vcan_scenarios import NODE_IDS, TEST_TIME_SCALE

WAIT_S = 3.0 * TEST_TIME_SCALE
SERVO_THREADS = ('ppm-servo-cycle', 'ppm-servo-supervisor', 'ppm-servo-worker',
                 'ppm-servo-events')


def once(function: Callable, error: Exception, times: int = 1) -> Callable:
    """Return ``function`` whose first ``times`` calls raise ``error`` instead (a method too)."""
    left = [times]
    lock = threading.Lock()

    def wrapper(*args: object, **kwargs: object) -> object:
        with lock:
            fire = left[0] > 0
            left[0] -= fire
        if fire:
            raise error
        return function(*args, **kwargs)
    return wrapper


def alive(system: DriveSystem) -> bool:
    """Whether every servo thread and the CAN receive thread of ``system`` run."""
    names = {thread.name for thread in threading.enumerate()}
    notifier = system._core.network.notifier
    return set(SERVO_THREADS) <= names and notifier.exception is None \
        and all(reader.is_alive() for reader in notifier._readers)


def recover(system: DriveSystem) -> None:
    """Reset the fault and enable: the system works again."""
    assert wait_until(lambda: State.QUICK_STOP_ACTIVE.value not in
                      [a.state for a in system.status().axes], WAIT_S)
    system.reset_fault()
    system.enable()
    system.send_setpoints(system.actual_positions())
    assert [a.state for a in system.status().axes] == [State.OPERATION_ENABLED.value] * 3


def internal_fault(system: DriveSystem, where: str) -> bool:
    """Whether an internal fault naming ``where`` is latched."""
    return any('internal error' in str(f) and where in str(f) for f in system.faults())


def test_cycle_thread_survives(monkeypatch: pytest.MonkeyPatch, enabled: DriveSystem) -> None:
    """An exception while sending a cycle's frames: latched as internal, SYNC goes on."""
    monkeypatch.setattr(in_thread.CycleThread, '_send',
                        once(in_thread.CycleThread._send, ZeroDivisionError()))
    assert wait_until(lambda: internal_fault(enabled, 'SYNC cycle'), WAIT_S)
    assert enabled.status().fault_causes == (FaultCause.INTERNAL,)
    cycles = enabled.status().cycles
    assert wait_until(lambda: enabled.status().cycles > cycles + 10, WAIT_S) and alive(enabled)
    recover(enabled)


def test_receive_thread_survives_a_failing_callback(monkeypatch: pytest.MonkeyPatch,
                                                    enabled: DriveSystem) -> None:
    """A TPDO check that raises: internal fault; the receive thread keeps taking TPDOs."""
    monkeypatch.setattr(callbacks, 'check_feedback',
                        once(callbacks.check_feedback, KeyError('statusword')))
    assert wait_until(lambda: internal_fault(enabled, 'TPDO1 handler'), WAIT_S)
    tpdo_time = enabled._core.drives[0].last_tpdo
    assert wait_until(lambda: enabled._core.drives[0].last_tpdo != tpdo_time, WAIT_S)
    assert alive(enabled)
    recover(enabled)


def test_supervisor_survives_and_keeps_the_heartbeat(monkeypatch: pytest.MonkeyPatch,
                                                     enabled: DriveSystem,
                                                     fakes: FakeDriveSet,
                                                     config: ServoConfig) -> None:
    """A failing timeout check: internal fault; master heartbeats go on (drives keep it)."""
    monkeypatch.setattr(supervisor.Monitor, '_check_timeouts',
                        once(supervisor.Monitor._check_timeouts, RuntimeError('boom')))
    assert wait_until(lambda: internal_fault(enabled, 'supervisor'), WAIT_S)
    time.sleep(2 * config.drive_consumer_timeout)
    assert all(fake.error_code != EMCY_HEARTBEAT_ERROR for fake in fakes)
    assert alive(enabled)
    recover(enabled)


def test_event_thread_survives_a_failing_listener(enabled: DriveSystem,
                                                  fakes: FakeDriveSet) -> None:
    """A listener that raises: the next listener and the next fault still get through."""
    seen: List[ServoError] = []

    def broken(error: ServoError) -> None:
        raise ValueError('listener bug')

    enabled.add_fault_listener(broken)
    enabled.add_fault_listener(seen.append)
    fakes.inject_fault(2, FaultKind.EMCY_FAULT)
    assert wait_until(lambda: len(seen) >= 1, WAIT_S)
    recover(enabled)
    fakes.inject_fault(3, FaultKind.EMCY_FAULT)
    assert wait_until(lambda: any(getattr(e, 'node_id', None) == 3 for e in seen), WAIT_S)
    assert alive(enabled)


def test_slow_listener_never_delays_the_master_heartbeat(enabled: DriveSystem,
                                                         fakes: FakeDriveSet,
                                                         config: ServoConfig) -> None:
    """A listener slower than the drives' consumer time: no drive loses the heartbeat."""
    called = threading.Event()

    def slow(error: ServoError) -> None:
        called.set()
        time.sleep(3 * config.drive_consumer_timeout)

    enabled.add_fault_listener(slow)
    fakes.inject_fault(2, FaultKind.EMCY_FAULT)
    assert called.wait(WAIT_S)
    time.sleep(2 * config.drive_consumer_timeout)
    assert [fakes[n].error_code for n in (1, 3)] == [0, 0]
    assert not any(f.error_code == EMCY_HEARTBEAT_ERROR for f in fakes)


def test_worker_survives_a_failed_late_bring_up(monkeypatch: pytest.MonkeyPatch,
                                                enabled: DriveSystem,
                                                fakes: FakeDriveSet) -> None:
    """A reboot whose reconfiguration raises: reported, and the next boot-up is taken."""
    monkeypatch.setattr(configure.BringUp, '_steps',
                        once(configure.BringUp._steps, OSError('EDS unreadable')))
    fakes[3].power_cycle()
    assert wait_until(lambda: enabled.status().axes[2].fault is not None
                      and 'EDS unreadable' in enabled.status().axes[2].fault, WAIT_S)
    assert alive(enabled)
    fakes[3].power_cycle()
    enabled.wait_configured(WAIT_S)
    recover(enabled)


def test_configure_threads_turn_any_exception_into_a_servo_error(
        monkeypatch: pytest.MonkeyPatch, channel: str, config: ServoConfig,
        fakes: FakeDriveSet) -> None:
    """A KeyError while configuring: configure raises a DriveError naming the drive."""
    monkeypatch.setattr(axis.AxisDrive, 'check_device_type',
                        once(axis.AxisDrive.check_device_type, KeyError(0x1000), times=3))
    with DriveSystem(config) as system:
        with pytest.raises(DriveError, match=r'node \d\): configuration failed: KeyError'):
            system.configure()
        assert alive(system)
        system.configure()
        assert [a.state for a in system.status().axes] == [State.SWITCHED_ON.value] * 3
    assert tuple(fakes.drives) == NODE_IDS
