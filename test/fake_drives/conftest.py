"""Fixtures of the fake drive tests: a fresh virtual CAN channel, a frame capture, drives.

Everything runs in-process on python-can's ``virtual`` bus.
"""

import itertools
import os
from typing import Iterator

import pytest

from ppm_driver.fake_drives import FakeDriveSet
from support.can_capture import Capture

NODE_IDS = (1, 2, 3)
_CHANNELS = itertools.count()


@pytest.fixture
def channel() -> str:
    """Return a virtual CAN channel name no other test uses."""
    return f'ppm-fake-test-{os.getpid()}-{next(_CHANNELS)}'


@pytest.fixture
def capture(channel: str) -> Iterator[Capture]:
    """Yield a bus endpoint that records every frame on the channel."""
    recorder = Capture('virtual', channel)
    yield recorder
    recorder.close()


@pytest.fixture
def fakes(channel: str, capture: Capture) -> Iterator[FakeDriveSet]:
    """Yield three fake drives (node IDs 1, 2, 3, default profile) on the channel."""
    drive_set = FakeDriveSet(channel, NODE_IDS)
    yield drive_set
    drive_set.close()
