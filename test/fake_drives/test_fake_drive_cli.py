"""``ppm-fake-drive``: options, the stdin control channel, its own process, signals."""

import signal
import subprocess
import sys
import threading

import argparse
import pytest

from ppm_driver.fake_drives import cli as fake_cli
from ppm_driver.fake_drives import FakeDriveSet, FaultKind
from ppm_driver.servo import State
from support.can_capture import Capture

FAKE = [sys.executable, '-m', 'ppm_driver.fake_drives.cli']


def test_fault_at_parsing() -> None:
    """SECONDS:KIND:NODE[:OPTIONS] parses; bad kinds and options are refused with a reason."""
    assert fake_cli.parse_fault_at('1.5:emcy_fault:2:code=0x3210') == (
        1.5, FaultKind.EMCY_FAULT, 2, {'code': 0x3210})
    assert fake_cli.parse_fault_at('0:bus_error:1:duration=0.2')[3] == {'duration': 0.2}
    for bad in ('1:nonsense:2', '1:silent', 'x:silent:1', '1:silent:1:speed=3'):
        with pytest.raises(argparse.ArgumentTypeError):
            fake_cli.parse_fault_at(bad)


def test_control_commands(channel: str, fakes: FakeDriveSet) -> None:
    """Commands fault, clear, status and bad ones, through the command handler."""
    assert fakes.wait_booted(2.0)
    reply = fake_cli.handle_command(fakes, ['fault', 'emcy_fault', '2', 'code=0x3210'])
    assert reply['ok'] and fakes[2].error_code == 0x3210
    assert fakes[2].state in (State.FAULT_REACTION_ACTIVE, State.FAULT)
    status = fake_cli.handle_command(fakes, ['status'])
    assert status['drives']['2']['error_code'] == 0x3210
    assert fake_cli.handle_command(fakes, ['fault', 'silent', '1'])['ok']
    assert not fakes[1].online
    assert fake_cli.handle_command(fakes, ['clear', 'silent', '1'])['ok'] and fakes[1].online
    for bad in (['fault', 'melt', '1'], ['fault', 'silent', '9'], ['dance']):
        assert not fake_cli.handle_command(fakes, bad)['ok']


def test_scheduled_fault_in_main(channel: str, capture: Capture) -> None:
    """--fault-at injects at the given time: the EMCY frame of node 1 appears on the bus."""
    code = []
    thread = threading.Thread(target=lambda: code.append(fake_cli.main(
        ['--interface', 'virtual', '--channel', channel, '--node-id', '1', '--duration', '1.5',
         '--fault-at', '0.3:emcy_fault:1:code=0x2310'])))
    thread.start()
    thread.join(10.0)
    assert code == [0]
    emcy = [data for can_id, data, *_ in capture.frames() if can_id == 0x081]
    assert emcy and emcy[0][:3] == bytes([0x10, 0x23, 0x03])
    assert any(frame.can_id == 0x701 and frame.data == bytes([0x00])      # the boot-up
               for frame in capture.frames())


def test_own_process_ready_and_sigterm() -> None:
    """As a process: one ready line, runs until SIGTERM, then 'stopped' and exit 0."""
    process = subprocess.Popen(FAKE + ['--interface', 'virtual', '--channel', 'ppm-sig',
                                       '--node-id', '1', '--node-id', '3'],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready = process.stdout.readline().strip()
        assert ready == 'ppm-fake-drive ready: nodes 1,3 on virtual/ppm-sig, profile strict'
        assert process.poll() is None
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    assert out.strip() == 'ppm-fake-drive stopped'


@pytest.mark.parametrize('args, code', [(['--node-id', '0'], 2), (['--node-id', '200'], 2),
                                        (['--interface', 'socketcan', '--channel',
                                          'ppmnosuch0', '--node-id', '1'], 1)])
def test_bad_start_exits_with_a_message(args: list, code: int) -> None:
    """Bad node IDs exit 2, a missing bus exits 1, each with a message and no traceback."""
    result = subprocess.run(FAKE + ['--interface', 'virtual', '--channel', 'x'] + args,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == code
    assert 'ppm-fake-drive' in result.stderr and 'Traceback' not in result.stderr


def test_profile_option_and_list(capsys: pytest.CaptureFixture) -> None:
    """--list-profiles prints every profile; a bad --profile is a usage error (exit 2)."""
    assert fake_cli.main(['--list-profiles']) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in ('strict', 'permissive', 'rpm_units',
                                           'minimal_objects', 'self_starting'))
    with pytest.raises(SystemExit) as raised:
        fake_cli.main(['--node-id', '1', '--profile', 'lenient'])
    assert raised.value.code == 2


def test_status_names_the_profile(channel: str) -> None:
    """The status reply says which profile the drives have, and their mode display."""
    with FakeDriveSet(channel, [1], profile='self_starting') as drives:
        assert drives.wait_booted(2.0)
        reply = fake_cli.handle_command(drives, ['status'])
    assert reply['profile'] == 'self_starting' and reply['drives']['1']['nmt'] == 'OPERATIONAL'
    assert reply['drives']['1']['mode'] == 0
