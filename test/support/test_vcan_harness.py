"""The vcan harness gives real SocketCAN: frames between processes, kernel filters, env, cwd."""

import concurrent.futures
import json
import os
from pathlib import Path
import subprocess
import sys
import uuid

import pytest

from support import can_endpoints

ENDPOINTS = str(Path(can_endpoints.__file__).resolve())
PYTHON_TIMEOUT_S = 180.0       # python + `import can` takes seconds in the TCG guest
SHELL_TIMEOUT_S = 30.0
ARPHRD_CAN = 280


@pytest.mark.vcan
def test_vcan0_is_a_can_interface(vcan):
    """vcan0 is a CAN interface (ARPHRD_CAN); the guest has no network device."""
    assert vcan.channel == 'vcan0'
    assert vcan.mode in ('native', 'qemu')
    done = vcan.run(['cat', f'/sys/class/net/{vcan.channel}/type'], SHELL_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) == ARPHRD_CAN
    if vcan.mode == 'qemu':
        interfaces = vcan.run(['ls', '/sys/class/net'], SHELL_TIMEOUT_S).stdout.split()
        assert sorted(interfaces) == ['lo', 'vcan0']  # -nic none: nothing can leave the guest


@pytest.mark.vcan
def test_command_gets_cwd_environment_output_and_exit_status(vcan):
    """The command runs in the caller's cwd with its environment; output and status come back."""
    script = ('pwd; echo "$ROS_AUTOMATIC_DISCOVERY_RANGE $ROS_DOMAIN_ID $PPM_HARNESS_VALUE"; '
              'echo to-stderr >&2; exit 7')
    done = vcan.run(['sh', '-c', script], SHELL_TIMEOUT_S, env={'PPM_HARNESS_VALUE': 'a b'})
    assert done.returncode == 7
    assert done.stdout.splitlines() == [
        os.getcwd(), f'LOCALHOST {os.environ["ROS_DOMAIN_ID"]} a b']
    assert done.stderr == 'to-stderr\n'


@pytest.mark.vcan
def test_command_reads_host_files_and_writes_the_shared_dir(vcan, tmp_path):
    """Host files are readable at their paths; shared_dir is writable and seen by the host."""
    host_file = tmp_path / 'written-by-host.txt'
    host_file.write_text('from the host\n')
    shared_file = Path(vcan.shared_dir) / f'written-by-command-{uuid.uuid4().hex}.txt'
    done = vcan.run(['sh', '-c', f'cat "{host_file}" > "{shared_file}"'], SHELL_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    assert shared_file.read_text() == 'from the host\n'


@pytest.mark.vcan
def test_timeout_raises_with_partial_output(vcan):
    """A command over its timeout is killed and raises TimeoutExpired with its output so far."""
    with pytest.raises(subprocess.TimeoutExpired) as expired:
        vcan.run(['sh', '-c', 'echo started; sleep 60'], 2.0)
    assert expired.value.stdout == 'started\n'


@pytest.mark.vcan
def test_frame_crosses_processes_and_kernel_filter_drops_other_ids(vcan):
    """Frames sent by one process reach another; kernel filters pass only the filtered ID."""
    ready_file = Path(vcan.shared_dir) / f'receiver-ready-{uuid.uuid4().hex}'
    arguments = [vcan.channel, str(ready_file), str(PYTHON_TIMEOUT_S / 2)]
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        receiving = pool.submit(vcan.run, [sys.executable, ENDPOINTS, 'receive', *arguments],
                                PYTHON_TIMEOUT_S)
        sending = pool.submit(vcan.run, [sys.executable, ENDPOINTS, 'send', *arguments],
                              PYTHON_TIMEOUT_S)
        received_run, sent_run = receiving.result(), sending.result()
    assert sent_run.returncode == 0, sent_run.stderr
    assert received_run.returncode == 0, received_run.stderr
    received, sent = json.loads(received_run.stdout), json.loads(sent_run.stdout)

    assert sent['receiver_pid'] == received['pid'] != sent['pid']
    assert received['unfiltered'] == sent['sent']
    accepted = [frame for frame in sent['sent'] if frame[0] == can_endpoints.FILTER_ID]
    assert len(accepted) < len(sent['sent'])
    assert received['filtered'] == accepted
    assert received['raw_filtered'] == accepted
