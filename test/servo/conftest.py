"""Fixtures of the servo tests: a fresh virtual CAN channel, fake drives, a frame capture.

Everything runs in-process on python-can's ``virtual`` bus, against fake drives of the default
(strict) profile unless a test says otherwise.  Cycle time, heartbeat periods and timeouts are
stretched by TEST_TIME_SCALE so that a loaded test machine does not cause spurious heartbeat
or PDO timeouts; no test asserts on timing.
"""

import dataclasses
import itertools
import os
from typing import Iterator

import pytest

from ppm_driver.fake_drives import FakeDriveSet
from ppm_driver.servo import DriveSystem, ServoConfig
from support.can_capture import Capture
from .servo_values import fixed_servo_config
from .vcan_scenarios import NODE_IDS, scaled_config, TEST_TIME_SCALE
_CHANNELS = itertools.count()


@pytest.fixture
def channel() -> str:
    """Return a virtual CAN channel name no other test uses."""
    return f'ppm-test-{os.getpid()}-{next(_CHANNELS)}'


#: How long configure() listens for another master in these tests [s]: 15 test cycles.
TEST_MASTER_LISTEN_S = 0.06


@pytest.fixture
def config(channel: str) -> ServoConfig:
    """Return the simulation servo config on this test's channel, time-scaled."""
    config = scaled_config(fixed_servo_config().with_bus('virtual', channel),
                           TEST_TIME_SCALE)
    return dataclasses.replace(config, timeouts=dataclasses.replace(
        config.timeouts, master_listen=TEST_MASTER_LISTEN_S))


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
