"""Fixtures of the servo tests: a fresh virtual CAN channel, fake drives, a frame capture.

Everything runs in-process on python-can's ``virtual`` bus.  Cycle time, heartbeat periods
and timeouts are stretched by TEST_TIME_SCALE so that a loaded test machine does not cause
spurious heartbeat or PDO timeouts; no test asserts on timing.
"""

import itertools
import os
from typing import Iterator

import pytest

from ppm_driver.servo import DriveSystem, FakeDriveSet, ServoConfig, load_servo_config
from vcan_scenarios import Capture, NODE_IDS, scaled_config

#: Stretch of all servo timing in the in-process tests (cycle 4 ms, heartbeat loss 1 s).
TEST_TIME_SCALE = 2.0
_CHANNELS = itertools.count()


@pytest.fixture
def channel() -> str:
    """Return a virtual CAN channel name no other test uses."""
    return f'ppm-test-{os.getpid()}-{next(_CHANNELS)}'


@pytest.fixture
def config(channel: str) -> ServoConfig:
    """Return the simulation servo config on this test's channel, time-scaled."""
    return scaled_config(load_servo_config('servo_sim').with_bus('virtual', channel),
                         TEST_TIME_SCALE)


@pytest.fixture
def capture(channel: str) -> Iterator[Capture]:
    """Yield a bus endpoint that records every frame on the channel."""
    recorder = Capture('virtual', channel)
    yield recorder
    recorder.close()


@pytest.fixture
def fakes(channel: str, capture: Capture) -> Iterator[FakeDriveSet]:
    """Yield three fake drives (node IDs 1, 2, 3) on the channel."""
    drive_set = FakeDriveSet(channel, NODE_IDS)
    yield drive_set
    drive_set.close()


@pytest.fixture
def system(config: ServoConfig, fakes: FakeDriveSet) -> Iterator[DriveSystem]:
    """Yield an open, configured DriveSystem (drives in SWITCHED ON)."""
    drive_system = DriveSystem(config)
    drive_system.open()
    try:
        drive_system.configure()
        yield drive_system
    finally:
        drive_system.close()


@pytest.fixture
def enabled(system: DriveSystem) -> DriveSystem:
    """Return the configured DriveSystem after enable() (OPERATION ENABLED)."""
    system.enable()
    return system
