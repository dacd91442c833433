"""``ppm_ipc``: the CAN bus between processes (python-can interface of canbus/ipc/bus.py)."""

import os
import signal
import subprocess
import sys
import time

import can
import pytest

from ppm_driver.canbus.ipc import bus as ipc_bus

#: A second process: joins the channel, echoes every frame back with ID + 1, until ID 0x7FF.
ECHO = '''
import sys, can
bus = can.Bus(interface="ppm_ipc", channel=sys.argv[1])
print("ready", flush=True)
while True:
    msg = bus.recv(10.0)
    if msg is None or msg.arbitration_id == 0x7FF:
        break
    bus.send(can.Message(arbitration_id=msg.arbitration_id + 1, data=msg.data,
                         is_extended_id=False))
bus.shutdown()
'''


@pytest.fixture
def channel(tmp_path, monkeypatch) -> str:
    """Return a channel name, its directory under this test's own tmp directory."""
    monkeypatch.setenv('PPM_CAN_IPC_DIR', str(tmp_path / 'ipc'))
    return f'ipc-test-{os.getpid()}'


def frame(can_id: int, data: bytes = b'', **kwargs) -> can.Message:
    """Return a standard frame."""
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False, **kwargs)


def test_frames_reach_every_other_endpoint_in_order_never_the_sender(channel: str) -> None:
    """Three endpoints: each frame reaches the two others, in the order sent."""
    with can.Bus(interface='ppm_ipc', channel=channel) as first, \
            can.Bus(interface='ppm_ipc', channel=channel) as second, \
            can.Bus(interface='ppm_ipc', channel=channel) as third:
        for number in range(20):
            first.send(frame(0x100 + number, bytes([number])))
        for bus in (second, third):
            got = [bus.recv(1.0) for _ in range(20)]
            assert [m.arbitration_id for m in got] == [0x100 + n for n in range(20)]
            assert [bytes(m.data) for m in got] == [bytes([n]) for n in range(20)]
        assert first.recv(0.1) is None                  # not its own frames
        third.send(frame(0x080))
        assert first.recv(1.0).arbitration_id == 0x080
        assert second.recv(1.0).arbitration_id == 0x080


def test_flags_and_timestamps(channel: str) -> None:
    """Extended, remote and error frames keep their flags; a sender's timestamp is kept."""
    with can.Bus(interface='ppm_ipc', channel=channel) as sender, \
            can.Bus(interface='ppm_ipc', channel=channel) as receiver:
        before = time.time()
        sender.send(frame(0x181, b'\x01\x02'))
        sender.send(can.Message(arbitration_id=0x1234567, is_extended_id=True, data=b'x'))
        sender.send(can.Message(arbitration_id=0x040, is_error_frame=True, data=bytes(8),
                                is_extended_id=False))
        sender.send(frame(0x700, b'\x05', timestamp=12.5))
        plain, extended, error, stamped = (receiver.recv(1.0) for _ in range(4))
        assert before <= plain.timestamp <= time.time()            # stamped when sent
        assert extended.is_extended_id and extended.arbitration_id == 0x1234567
        assert error.is_error_frame and not plain.is_error_frame
        assert stamped.timestamp == 12.5                          # the sender's own


def test_channels_are_apart(channel: str) -> None:
    """Two channels (two simulations) never see each other's frames."""
    with can.Bus(interface='ppm_ipc', channel=channel) as ours, \
            can.Bus(interface='ppm_ipc', channel=channel + '-other') as theirs, \
            can.Bus(interface='ppm_ipc', channel=channel + '-other') as listener:
        theirs.send(frame(0x080))
        assert listener.recv(1.0) is not None
        assert ours.recv(0.2) is None


def test_send_only_endpoint_gets_nothing_and_reaches_newcomers(channel: str) -> None:
    """A send-only endpoint (the SYNC cycle's) gets no frame and reaches later endpoints."""
    with can.Bus(interface='ppm_ipc', channel=channel, receive=False) as sender, \
            can.Bus(interface='ppm_ipc', channel=channel) as early:
        early.send(frame(0x181))
        late = can.Bus(interface='ppm_ipc', channel=channel)
        try:
            sender.send(frame(0x080))
            assert early.recv(1.0).arbitration_id == 0x080
            assert late.recv(1.0).arbitration_id == 0x080
        finally:
            late.shutdown()
        assert sender.dropped == 0


def test_a_peer_that_does_not_read_loses_frames_without_blocking(channel: str) -> None:
    """The sender never blocks: frames for a full peer are dropped and counted."""
    with can.Bus(interface='ppm_ipc', channel=channel) as sender, \
            can.Bus(interface='ppm_ipc', channel=channel):
        start = time.monotonic()
        for _ in range(100_000):
            sender.send(frame(0x201, bytes(6)))
        assert sender.dropped > 0
        assert time.monotonic() - start < 30.0


def test_across_processes_and_a_killed_peer(channel: str) -> None:
    """A peer process echoes frames; SIGKILLed, it is dropped; a newcomer removes its file."""
    env = dict(os.environ)
    echo = subprocess.Popen([sys.executable, '-c', ECHO, channel], stdout=subprocess.PIPE,
                            text=True, env=env)
    try:
        assert echo.stdout.readline().strip() == 'ready'
        with can.Bus(interface='ppm_ipc', channel=channel) as bus:
            for number in range(50):
                bus.send(frame(0x100, bytes([number])))
                answer = bus.recv(5.0)
                assert answer.arbitration_id == 0x101 and answer.data[0] == number
            os.kill(echo.pid, signal.SIGKILL)
            echo.wait(10)
            bus.send(frame(0x100))                     # finds the peer gone, no error
            assert len(ipc_bus.list_peers(channel)) == 2   # its socket file is left ...
            with can.Bus(interface='ppm_ipc', channel=channel) as newcomer:
                assert len(ipc_bus.list_peers(channel)) == 2   # ... until a newcomer looks
                bus.send(frame(0x080))
                assert newcomer.recv(1.0).arbitration_id == 0x080
    finally:
        if echo.poll() is None:
            echo.kill()
        echo.wait()
        echo.stdout.close()


def test_the_last_endpoint_removes_the_channel_directory(channel: str) -> None:
    """Nothing is left behind: the socket files and, with the last endpoint, the directory."""
    directory = ipc_bus.channel_directory(channel)
    first = can.Bus(interface='ppm_ipc', channel=channel)
    second = can.Bus(interface='ppm_ipc', channel=channel)
    assert len(ipc_bus.list_peers(channel)) == 2
    assert directory.stat().st_mode & 0o777 == 0o700
    assert directory.parent.stat().st_mode & 0o777 == 0o700
    first.shutdown()
    assert len(ipc_bus.list_peers(channel)) == 1
    second.shutdown()
    assert not directory.exists()


@pytest.mark.parametrize('name', ['', 'a/b', 'x' * 65, 'spa ce'])
def test_bad_channel_names_are_refused(channel: str, name: str) -> None:
    """A channel name that is not a plain short word is refused with the rule."""
    with pytest.raises(can.CanInitializationError, match='ppm_ipc channel'):
        can.Bus(interface='ppm_ipc', channel=name)
