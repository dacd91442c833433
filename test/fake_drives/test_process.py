"""``ppm-fake-drive`` as a child process: ready, commands answered, faults, close."""

import os
import pathlib

import pytest

from ppm_driver.fake_drives import FakeDriveError, FakeDriveProcess, FaultKind


@pytest.fixture
def ipc_env(tmp_path: pathlib.Path) -> dict:
    """Return an environment whose ``ppm_ipc`` channels live in this test's directory."""
    return dict(os.environ, PPM_CAN_IPC_DIR=str(tmp_path))


def test_commands_and_close(ipc_env: dict) -> None:
    """The child answers status, positions and fault commands; close ends it."""
    process = FakeDriveProcess('ppm_ipc', f'fake-process-{os.getpid()}', [1, 2],
                               initial_positions={2: 1234}, env=ipc_env)
    try:
        assert process.running
        status = process.status()
        assert status['ok'] and sorted(status['drives']) == ['1', '2']
        assert process.positions()[2] == 1234
        assert process.inject(1, FaultKind.HEARTBEAT_STOP)['ok']
        assert process.clear(1, FaultKind.HEARTBEAT_STOP)['ok']
        refused = process.command('fault heartbeat_stop 9')
        assert not refused['ok'] and 'node ID 9' in str(refused['error'])
    finally:
        process.close()
    assert not process.running
    assert process.command('status')['ok'] is False        # gone: an answer, no exception


def test_child_that_cannot_start_says_why(ipc_env: dict) -> None:
    """A bus that cannot open: FakeDriveError with the child's own last error line."""
    with pytest.raises(FakeDriveError, match='did not start: .*ppmnosuch0'):
        FakeDriveProcess('socketcan', 'ppmnosuch0', [1], env=ipc_env)
