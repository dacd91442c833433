"""CycleProcess on its own: the SYNC cycle's child process on a ``ppm_ipc`` bus.

A python-can endpoint on the same channel sees what the child sends: SYNC, then the RPDO1 of
each slot the master wrote, with the targets queued for the SYNC at which they apply.
"""

import dataclasses
import itertools
import os
import pathlib
import struct
import time
from typing import Iterator, List, Tuple

import can
import pytest

from ppm_driver.servo import BusError, ServoConfig
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.cycle.in_process import CycleProcess
from ..servo_values import fixed_servo_config

COB_SYNC = 0x080
COB_RPDO1 = 0x201
#: Cycle time of these tests [s]: slow enough for a loaded machine, fast enough to be short.
CYCLE_S = 0.004
#: How long a test waits for frames or for the child [s].
WAIT_S = 20.0
_CHANNELS = itertools.count()

Frame = Tuple[int, bytes]


def rpdo1(target: int, controlword: int = 0x0F) -> bytes:
    """Return RPDO1 data: controlword (16 bit) and target (32 bit, at byte 2)."""
    return struct.pack('<Hi', controlword, target)


def children(channel: str) -> List[int]:
    """Return the process IDs of cycle children on ``channel`` (from /proc)."""
    found = []
    for entry in pathlib.Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if b'ppm_driver.servo.cycle.in_process' in argv and channel.encode() in argv:
            found.append(int(entry.name))
    return found


def receive(listener: can.BusABC, syncs: int) -> List[Frame]:
    """Return the frames received until ``syncs`` SYNCs and the frames after the last one."""
    frames: List[Frame] = []
    deadline = time.monotonic() + WAIT_S
    seen = 0
    while time.monotonic() < deadline:
        message = listener.recv(0.05)
        if message is None:
            if seen >= syncs:
                break
            continue
        if message.arbitration_id == COB_SYNC:
            if seen == syncs:
                break
            seen += 1
        frames.append((message.arbitration_id, bytes(message.data)))
    assert seen == syncs, f'{seen} of {syncs} SYNCs within {WAIT_S} s'
    return frames


def targets_after_each_sync(frames: List[Frame]) -> List[int]:
    """Return the target of the RPDO1 that followed each SYNC, in order."""
    targets = []
    for (cob_id, _), (next_cob, data) in zip(frames, frames[1:]):
        if cob_id == COB_SYNC and next_cob == COB_RPDO1:
            targets.append(struct.unpack('<Hi', data)[1])
    return targets


@pytest.fixture
def config() -> ServoConfig:
    """Return the test configuration on a ppm_ipc channel of its own."""
    channel = f'ppm-cycle-test-{os.getpid()}-{next(_CHANNELS)}'
    return dataclasses.replace(fixed_servo_config().with_bus('ppm_ipc', channel),
                               cycle_time=CYCLE_S)


@pytest.fixture
def listener(config: ServoConfig) -> Iterator[can.BusABC]:
    """Yield an endpoint on the cycle's channel, opened before the child."""
    bus = can.Bus(interface='ppm_ipc', channel=config.channel)
    yield bus
    bus.shutdown()


@pytest.fixture
def cycle(config: ServoConfig) -> Iterator[CycleProcess]:
    """Yield a CycleProcess whose child is launched; closed afterwards."""
    process = CycleProcess(SystemCore(config))
    process.launch()
    yield process
    process.close()


def test_the_child_sends_sync_then_the_rpdo_of_each_slot(cycle: CycleProcess,
                                                         listener: can.BusABC) -> None:
    """Started: SYNC every cycle, then the RPDO1 written into the slot; counted in the table."""
    cycle.table.write_slot(0, COB_RPDO1, rpdo1(100), 100, 1, 2, True)
    assert not cycle.running
    cycle.start()
    assert cycle.running and cycle.echoes_sync
    frames = receive(listener, 5)
    assert frames[:4] == [(COB_SYNC, b''), (COB_RPDO1, rpdo1(100))] * 2
    assert {cob_id for cob_id, _ in frames} == {COB_SYNC, COB_RPDO1}
    assert cycle.table.syncs_sent >= 5


def test_queued_targets_go_out_before_the_sync_they_apply_at(
        cycle: CycleProcess, listener: can.BusABC) -> None:
    """Targets queued for SYNCs 6..8 follow SYNCs 5..7; then the last one is held."""
    cycle.table.write_slot(0, COB_RPDO1, rpdo1(100), 100, 1, 2, True)
    for number in (6, 7, 8):
        cycle.table.queue_target(0, number, 1000 + number, 1)
    cycle.start()
    assert targets_after_each_sync(receive(listener, 10)) == [
        100, 100, 100, 100, 1006, 1007, 1008, 1008, 1008, 1008]
    assert cycle.table.target_change(0, 6, 8) == 2


def test_stop_silences_the_child_and_close_ends_it(cycle: CycleProcess, config: ServoConfig,
                                                   listener: can.BusABC) -> None:
    """stop(): no more SYNC, the child stays; close(): the child process is gone."""
    cycle.start()
    receive(listener, 3)
    assert len(children(config.channel)) == 1
    cycle.stop()
    assert not cycle.running
    time.sleep(10 * CYCLE_S)
    while listener.recv(0.0) is not None:
        pass                                             # frames sent before the stop
    sent = cycle.table.syncs_sent
    time.sleep(10 * CYCLE_S)
    assert listener.recv(5 * CYCLE_S) is None and cycle.table.syncs_sent == sent
    assert len(children(config.channel)) == 1
    cycle.close()
    deadline = time.monotonic() + WAIT_S
    while children(config.channel) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert children(config.channel) == []


def test_a_child_that_cannot_open_its_bus_is_a_bus_error(config: ServoConfig) -> None:
    """A bus the child cannot open: start() raises BusError naming it; no child is left."""
    missing = f'ppmnone{os.getpid() % 10000}'
    process = CycleProcess(SystemCore(config.with_bus('socketcan', missing)))
    try:
        with pytest.raises(BusError, match=missing) as info:
            process.start()
        assert 'did not start' in str(info.value)
        assert not process.running
        assert children(missing) == []
    finally:
        process.close()
