"""The power stage: a quick stop during homing or enable ends it at once; homing offsets.

No fault is latched and nothing overrides the quick stop; a drive without a home offset
object 0x607C is homed with the offset kept by the master.  Run through DriveSystem against
the in-process fake drives.
"""

import dataclasses
import threading

from ppm_driver import cia402
from ppm_driver.fake_drives import FakeDriveSet, FaultKind
from ppm_driver.fake_drives.profiles import STRICT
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


#: Homing offsets [m] of the axes in the home offset tests (y2 counts down).
HOME_OFFSETS = (0.01, -0.02, 0.03)


def test_homing_without_0x607c_applies_the_offset_in_the_master(
        channel: str, config: ServoConfig) -> None:
    """No 0x607C: after homing the axes read homing_offset and the limits do not shift."""
    axes = tuple(dataclasses.replace(axis, homing_offset=offset, homing_method=35)
                 for axis, offset in zip(config.axes, HOME_OFFSETS))
    homed_config = dataclasses.replace(config, axes=axes)
    no_home_offset = dataclasses.replace(
        STRICT, name='no_home_offset',
        absent_objects=STRICT.absent_objects | {cia402.OD_HOME_OFFSET})
    with FakeDriveSet(channel, NODE_IDS, profile=no_home_offset) as fakes, \
            DriveSystem(homed_config) as system:
        system.configure()
        system.home()
        assert all(axis.homed for axis in system.status().axes)
        for fake in fakes:
            assert fake.position == 0                  # the drive's home is its zero
        for axis, position, offset in zip(axes, system.actual_positions(), HOME_OFFSETS):
            assert abs(position - offset) <= axis.scaling.resolution
        for fake, axis, offset in zip(fakes, axes, HOME_OFFSETS):
            counts = [round(axis.direction * axis.scaling.counts_per_metre * (limit - offset))
                      for limit in (axis.lower_limit, axis.upper_limit)]
            assert fake.parameter(cia402.OD_SOFTWARE_POSITION_LIMIT, 1) == min(counts)
            assert fake.parameter(cia402.OD_SOFTWARE_POSITION_LIMIT, 2) == max(counts)
        system.enable()
        targets = tuple(offset + 0.001 for offset in HOME_OFFSETS)
        system.send_setpoints(targets)
        system.wait_for_cycle(5.0, cycles=20)
        for fake, axis in zip(fakes, axes):             # 1 mm from the home, in drive counts
            expected = round(axis.direction * axis.scaling.counts_per_metre * 0.001)
            assert abs(fake.position - expected) <= 1
        assert not system.faulted


def test_homing_with_0x607c_leaves_the_offset_to_the_drive(
        channel: str, config: ServoConfig) -> None:
    """With 0x607C the drive's position is the offset; the master's reference is unchanged."""
    axes = tuple(dataclasses.replace(axis, homing_offset=offset, homing_method=35)
                 for axis, offset in zip(config.axes, HOME_OFFSETS))
    with FakeDriveSet(channel, NODE_IDS) as fakes, \
            DriveSystem(dataclasses.replace(config, axes=axes)) as system:
        system.configure()
        system.home()
        for fake, axis, offset in zip(fakes, axes, HOME_OFFSETS):
            assert fake.position == axis.scaling.position_to_counts(offset)
        for axis, position, offset in zip(axes, system.actual_positions(), HOME_OFFSETS):
            assert abs(position - offset) <= axis.scaling.resolution
