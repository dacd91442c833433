"""Node guarding: the master guards the drives that have no consumer heartbeat 0x1016.

Pure parts (guard time and life time factor, the toggle check) and the master against fake
drives whose object dictionary is the shipped one without 0x1016 and with 0x100C/0x100D, as
a Copley Accelnet has; and against files limiting 0x1016:01 to 65535 (a drive that cannot take
the master's node ID there).
"""

import dataclasses
import pathlib
import re
from typing import Iterator, List, Optional, Tuple

import can
import pytest

from ppm_driver.config_paths import find_config
from ppm_driver.fake_drives import FakeDriveSet, FaultKind
from ppm_driver.servo import DriveObjectError, DriveSystem, ServoConfig, ServoConfigError
from ppm_driver.servo.status import FaultCause
from ppm_driver.servo.supervision.guarding import NodeGuard, guarding_values
from support.can_capture import Capture, wait_until
from support.eds_fragments import GUARDING_OBJECTS
from ..vcan_scenarios import NODE_IDS, TEST_TIME_SCALE

WAIT_S = 3.0 * TEST_TIME_SCALE


def shipped_eds() -> str:
    """Return the text of the shipped fake drive EDS."""
    path = find_config('ppm_fake_drive.eds')
    assert path is not None
    return pathlib.Path(path).read_text()


def variant_eds(directory: pathlib.Path, name: str, consumer_heartbeat: bool,
                guarding: bool, consumer_high_limit: Optional[int] = None) -> str:
    """Write a variant of the shipped EDS; return its path."""
    text = shipped_eds()
    if not consumer_heartbeat:
        text = re.sub(r'\[1016(sub\d+)?\]\n(?:[^\[\n][^\n]*\n|\n)*', '', text)
        text = text.replace('=0x1016\n', '=0x1017\n')
    elif consumer_high_limit is not None:
        text = text.replace('ParameterName=Consumer heartbeat time 1\n',
                            f'ParameterName=Consumer heartbeat time 1\n'
                            f'HighLimit=0x{consumer_high_limit:X}\n')
    if guarding:
        text += GUARDING_OBJECTS
    path = directory / f'{name}.eds'
    path.write_text(text)
    return str(path)


@pytest.fixture
def guarded_eds(tmp_path: pathlib.Path) -> str:
    """Return an EDS with node guarding and without a consumer heartbeat."""
    return variant_eds(tmp_path, 'guarded', consumer_heartbeat=False, guarding=True)


def guarding_requests(frames: List, node_id: int) -> int:
    """Count the remote requests (no data) on 0x700 + node ID."""
    return sum(1 for f in frames if f.can_id == 0x700 + node_id and not f.data)


def guarding_answers(frames: List, node_id: int) -> List[int]:
    """Return the answer bytes on 0x700 + node ID."""
    return [f.data[0] for f in frames if f.can_id == 0x700 + node_id and len(f.data) == 1]


# ---------------------------------------------------------------------------------------
# Pure parts


def test_guarding_values_give_at_least_the_consumer_timeout() -> None:
    """Guard time = heartbeat period; guard time x factor >= drive_consumer_timeout."""
    assert guarding_values(0.1, 0.35) == (100, 4)
    assert guarding_values(0.05, 0.1) == (50, 2)
    with pytest.raises(ServoConfigError, match='life time factor'):
        guarding_values(0.001, 1.0)          # factor 1000 does not fit UNSIGNED8


def test_node_guard_checks_the_toggle_and_plans_requests() -> None:
    """The first answer sets the reference; then the toggle must alternate."""
    guard = NodeGuard(2, 0.1, active=True)
    assert guard.cob_id == 0x702
    assert guard.take_answer(0x7F)           # toggle 0, pre-operational
    assert guard.take_answer(0x85)           # toggle 1, operational
    assert not guard.take_answer(0x85)       # toggle 1 again: an answer was lost
    guard.restart()
    assert guard.take_answer(0x05)
    assert guard.request_due(10.0) and not guard.request_due(10.05)
    assert guard.request_due(10.1)
    guard.active = False
    assert not guard.request_due(20.0)


# ---------------------------------------------------------------------------------------
# Against fake drives


@pytest.fixture
def guarded(channel: str, config: ServoConfig, capture: Capture,
            guarded_eds: str) -> Iterator[Tuple[DriveSystem, FakeDriveSet]]:
    """Yield a configured DriveSystem whose drives have node guarding and no 0x1016."""
    with FakeDriveSet(channel, NODE_IDS, eds=guarded_eds) as fakes, \
            DriveSystem(dataclasses.replace(config, eds=guarded_eds)) as system:
        system.configure()
        yield system, fakes


def test_guarded_drives_come_up_and_enable(guarded: Tuple[DriveSystem, FakeDriveSet],
                                           capture: Capture) -> None:
    """Configure: 0x1017 = 0, 0x100C/0x100D set; requests and toggling answers; enable."""
    system, fakes = guarded
    config = system.config
    guard_ms, factor = guarding_values(config.heartbeat_period, config.drive_consumer_timeout)
    for fake in fakes:
        assert fake.node.sdo[0x1017].raw == 0
        assert fake.node.sdo[0x100C].raw == guard_ms
        assert fake.node.sdo[0x100D].raw == factor
    capture.restart()
    system.wait_for_cycle(WAIT_S, cycles=round(4 * config.heartbeat_period / config.cycle_time))
    frames = capture.frames()
    for node_id in NODE_IDS:
        assert guarding_requests(frames, node_id) >= 2
        answers = guarding_answers(frames, node_id)
        assert len(answers) >= 2 and all(a & 0x7F == 0x05 for a in answers)   # operational
        toggles = [a >> 7 for a in answers]
        assert all(t != u for t, u in zip(toggles, toggles[1:]))
    system.enable()
    assert not system.faulted
    assert all(axis.enabled and axis.heartbeat_ok for axis in system.status().axes)


def test_missing_guarding_answers_are_a_lost_drive(
        guarded: Tuple[DriveSystem, FakeDriveSet]) -> None:
    """A drive that stops answering: the fault a lost heartbeat is, naming node guarding."""
    system, fakes = guarded
    system.enable()
    fakes.inject_fault(2, FaultKind.HEARTBEAT_STOP)     # no frames on 0x702
    assert wait_until(lambda: system.faulted, WAIT_S)
    axis = system.status().axes[1]
    assert axis.fault_cause is FaultCause.HEARTBEAT_LOST
    assert 'node guarding answers lost' in axis.fault
    assert not any(a.enabled for a in system.status().axes)


def test_a_toggle_that_does_not_alternate_is_a_lost_drive(
        guarded: Tuple[DriveSystem, FakeDriveSet], channel: str) -> None:
    """Two answers with the same toggle bit (one lost in between): a latched fault."""
    system, _ = guarded
    with can.Bus(interface='virtual', channel=channel) as intruder:
        for _ in range(2):   # whatever the real answers in between, one toggle repeats
            intruder.send(can.Message(arbitration_id=0x703, data=[0x85],
                                      is_extended_id=False))
        assert wait_until(lambda: system.faulted, WAIT_S)
    axis = system.status().axes[2]
    assert axis.fault_cause is FaultCause.HEARTBEAT_LOST
    assert 'toggle bit' in axis.fault


def test_drive_without_heartbeat_consumer_or_guarding_is_refused(
        channel: str, config: ServoConfig, tmp_path: pathlib.Path) -> None:
    """Neither 0x1016 nor 0x100C/0x100D: refused, naming both, before any parameter."""
    eds = variant_eds(tmp_path, 'unguarded', consumer_heartbeat=False, guarding=False)
    with FakeDriveSet(channel, NODE_IDS, eds=eds), \
            DriveSystem(dataclasses.replace(config, eds=eds)) as system:
        with pytest.raises(DriveObjectError, match=r'neither a consumer heartbeat 0x1016 '
                           r'nor node guarding 0x100C/0x100D') as caught:
            system.configure()
        assert eds in str(caught.value)
        assert all(axis.phase == 'absent' for axis in system.status().axes)


def test_consumer_heartbeat_limited_by_the_file_uses_node_guarding(
        channel: str, config: ServoConfig, capture: Capture, tmp_path: pathlib.Path) -> None:
    """0x1016:01 limited to 65535 (no room for the master's node ID), 0x100C/0x100D there."""
    eds = variant_eds(tmp_path, 'limited', consumer_heartbeat=True, guarding=True,
                      consumer_high_limit=0xFFFF)
    with FakeDriveSet(channel, NODE_IDS, eds=eds) as fakes, \
            DriveSystem(dataclasses.replace(config, eds=eds)) as system:
        system.configure()
        assert all(fake.node.sdo[0x1017].raw == 0 for fake in fakes)
        assert all(fake.node.sdo[0x1016][1].raw == 0 for fake in fakes)   # never written
        capture.restart()
        system.enable()
        assert wait_until(lambda: all(guarding_answers(capture.frames(), n)
                                      for n in NODE_IDS), WAIT_S)


def test_consumer_heartbeat_limited_without_guarding_says_the_fix(
        channel: str, config: ServoConfig, tmp_path: pathlib.Path) -> None:
    """0x1016:01 limited to 65535 and no node guarding: one error with the fix."""
    eds = variant_eds(tmp_path, 'limited', consumer_heartbeat=True, guarding=False,
                      consumer_high_limit=0xFFFF)
    with FakeDriveSet(channel, NODE_IDS, eds=eds), \
            DriveSystem(dataclasses.replace(config, eds=eds)) as system:
        with pytest.raises(DriveObjectError) as caught:
            system.configure()
    message = str(caught.value)
    assert '0x1016:01 = 0x007F' in message and 'limits 0x1016:01 to 65535' in message
    assert 'HighLimit of [1016sub1]' in message


def test_consumer_heartbeat_refused_for_range_by_the_drive_turns_to_guarding(
        channel: str, config: ServoConfig, capture: Capture, tmp_path: pathlib.Path) -> None:
    """The master's file allows 0x1016:01, the drive refuses it for range: node guarding."""
    drive_eds = variant_eds(tmp_path, 'drive', consumer_heartbeat=True, guarding=True,
                            consumer_high_limit=0xFFFF)
    master_eds = variant_eds(tmp_path, 'master', consumer_heartbeat=True, guarding=True)
    with FakeDriveSet(channel, NODE_IDS, eds=drive_eds) as fakes, \
            DriveSystem(dataclasses.replace(config, eds=master_eds)) as system:
        system.configure()
        assert all(fake.node.sdo[0x1017].raw == 0 for fake in fakes)
        capture.restart()
        assert wait_until(lambda: all(guarding_answers(capture.frames(), n)
                                      for n in NODE_IDS), WAIT_S)
        system.enable()
        assert not system.faulted
