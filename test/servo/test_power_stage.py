"""The power stage: a quick stop during homing or enable ends it at once.

No fault is latched and nothing overrides the quick stop; run through DriveSystem against the
in-process fake drives.
"""

import dataclasses
import threading

from ppm_driver.fake_drives import FakeDriveSet, FaultKind
from ppm_driver.servo import DriveSystem, QuickStopInterruptError, ServoConfig, State
from .vcan_scenarios import NODE_IDS

#: Homing that cannot finish within the test: 1 mm/s towards a switch 0.9 m away.
SLOW_HOMING = {'homing_method': 17, 'homing_speed': 0.001}


def test_quick_stop_interrupts_homing(channel: str, config: ServoConfig) -> None:
    """home() in one thread, quick_stop() in another: home raises QuickStopInterruptError."""
    axes = tuple(dataclasses.replace(axis, **SLOW_HOMING) for axis in config.axes)
    slow = dataclasses.replace(config, axes=axes, timeouts=dataclasses.replace(
        config.timeouts, homing=600.0))
    with FakeDriveSet(channel, NODE_IDS), DriveSystem(slow) as system:
        system.configure()
        outcome = []

        def home() -> None:
            try:
                system.home()
                outcome.append(None)
            except QuickStopInterruptError as error:
                outcome.append(error)

        thread = threading.Thread(target=home)
        thread.start()
        system.wait_for_cycle(5.0, cycles=50)       # the homing is under way
        assert thread.is_alive() and not outcome
        system.quick_stop()
        thread.join(30.0)                           # far less than the 600 s homing timeout
        assert not thread.is_alive()
        assert isinstance(outcome[0], QuickStopInterruptError)
        status = system.status()
        assert not status.faulted and not any(axis.homed for axis in status.axes)
        assert all(axis.mode == 8 for axis in status.axes)
        system.enable()
        assert [axis.state for axis in system.status().axes] == \
            [State.OPERATION_ENABLED.value] * 3


def test_quick_stop_interrupts_an_enable_and_is_not_overridden(
        channel: str, config: ServoConfig) -> None:
    """enable() waits for a drive refusing transition 4; a quick stop ends it, no fault.

    The walk must not command the drives towards OPERATION ENABLED after the quick stop: once
    the refusal is cleared, the drives stay where the quick stop left them.
    """
    patient = dataclasses.replace(config, timeouts=dataclasses.replace(config.timeouts,
                                                                       enable=600.0))
    with FakeDriveSet(channel, NODE_IDS) as fakes, DriveSystem(patient) as system:
        system.configure()
        fakes[2].inject_fault(FaultKind.REFUSE_ENABLE)
        outcome = []

        def enable() -> None:
            try:
                system.enable()
                outcome.append(None)
            except QuickStopInterruptError as error:
                outcome.append(error)

        thread = threading.Thread(target=enable)
        thread.start()
        system.wait_for_cycle(5.0, cycles=50)
        assert thread.is_alive() and not outcome
        system.quick_stop()
        thread.join(30.0)
        assert not thread.is_alive() and isinstance(outcome[0], QuickStopInterruptError)
        fakes[2].clear_fault(FaultKind.REFUSE_ENABLE)
        system.wait_for_cycle(5.0, cycles=50)
        status = system.status()
        assert not status.faulted
        assert State.OPERATION_ENABLED.value not in [axis.state for axis in status.axes]
