"""NMT enter pre-operational is sent again when a drive's next state report shows another state.

A self-starting drive may go OPERATIONAL by itself just after the master's command; the
master then sends the command again, a bounded number of times, and logs it.
"""

import dataclasses
import logging
from typing import List

import pytest

from ppm_driver.fake_drives import FakeDriveSet, FaultKind
from ppm_driver.servo import DriveSystem, DriveTimeoutError, ServoConfig
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.drive.supervision_setup import NMT_COMMAND_RETRIES, SupervisionSetup
from support.can_capture import Capture, wait_until
from ..vcan_scenarios import NODE_IDS, TEST_TIME_SCALE

WAIT_S = 3.0 * TEST_TIME_SCALE
ENTER_PRE_OPERATIONAL = 0x80
START = 0x01
CROSSING_NODE = 3


def pre_operational_commands(capture: Capture, node_id: int) -> int:
    """Count the NMT enter pre-operational commands to ``node_id`` on the bus."""
    return sum(1 for f in capture.frames()
               if f.can_id == 0 and f.data == bytes([ENTER_PRE_OPERATIONAL, node_id]))


def test_drive_crossing_the_command_gets_it_again(channel: str, config: ServoConfig,
                                                  capture: Capture,
                                                  caplog: pytest.LogCaptureFixture) -> None:
    """Drive 3 goes OPERATIONAL right after the first enter pre-operational: sent again."""
    caplog.set_level(logging.WARNING, logger='ppm_driver.servo')
    with FakeDriveSet(channel, NODE_IDS, profile='self_starting') as fakes:
        crossing = fakes[CROSSING_NODE]
        crossed: List[str] = []
        # Its heartbeats are held until it has crossed the command, so that the first one
        # the master sees after the command shows OPERATIONAL.
        crossing.inject_fault(FaultKind.HEARTBEAT_STOP)

        def cross(can_id: int, data: bytearray, timestamp: float) -> None:
            """After the fake has taken the command (subscribed after it): start by itself."""
            if bytes(data) == bytes([ENTER_PRE_OPERATIONAL, CROSSING_NODE]) and not crossed:
                crossed.append(crossing.nmt_state)
                crossing.node.nmt.send_command(START)
                crossing.clear_fault(FaultKind.HEARTBEAT_STOP)

        fakes.network.subscribe(0, cross)
        with DriveSystem(config) as system:
            system.configure()
            assert crossed == ['PRE-OPERATIONAL']
            assert all(axis.phase == 'ready' for axis in system.status().axes)
            assert pre_operational_commands(capture, CROSSING_NODE) == 2
            assert wait_until(lambda: any('sending it again (1 of' in r.getMessage()
                                          and f'node {CROSSING_NODE}' in r.getMessage()
                                          for r in caplog.records), WAIT_S)
            system.enable()
            assert not system.faulted


class _Nmt:
    """NMT of a stub drive that goes OPERATIONAL again after every command."""

    def __init__(self, core: SystemCore, drive: '_Drive') -> None:
        self.core, self.drive, self.commands = core, drive, []

    def send_command(self, command: int) -> None:
        self.commands.append(command)
        with self.core.lock:
            self.drive.heartbeats += 1
            self.drive.nmt_state = 'OPERATIONAL'
            self.core.changed.notify_all()


class _Node:
    def __init__(self, core: SystemCore, drive: '_Drive') -> None:
        self.nmt = _Nmt(core, drive)


class _Drive:
    """Just what the pre-operational step uses of a drive (one with node guarding)."""

    node_id, name, eds = 3, 'y3', 'stub.eds'

    def __init__(self, core: SystemCore) -> None:
        self.heartbeats = 0
        self.nmt_state = 'OPERATIONAL'
        self.node = _Node(core, self)

    def label(self) -> str:
        return 'y3 (node 3)'

    def in_eds(self, index: int, subindex: int = 0) -> bool:
        return index in (0x100C, 0x100D)


def test_the_command_is_sent_again_a_bounded_number_of_times(config: ServoConfig) -> None:
    """A drive that always shows OPERATIONAL: 1 + NMT_COMMAND_RETRIES commands, then refused."""
    quick = dataclasses.replace(config, timeouts=dataclasses.replace(config.timeouts,
                                                                     state=0.3))
    core = SystemCore(quick)
    writes: List[int] = []
    setup = SupervisionSetup(core, lambda drive, write: writes.append(write.obj.index))
    drive = _Drive(core)
    with pytest.raises(DriveTimeoutError, match=f'sent {1 + NMT_COMMAND_RETRIES} times '
                       r'\(last state OPERATIONAL\)'):
        setup.enter_pre_operational(drive)
    assert drive.node.nmt.commands == [ENTER_PRE_OPERATIONAL] * (1 + NMT_COMMAND_RETRIES)
    assert writes == [0x1017, 0x100C, 0x100D]      # node guarding set up, heartbeat off
