"""Opening a bus: send-only endpoints, bit rates, and a message that says what to do."""

import os
import pathlib
from typing import Dict

import can
import pytest

from ppm_driver.canbus import BusOpenError, CanBusError, open_bus
from ppm_driver.canbus.ipc import bus as ipc_bus


@pytest.fixture
def ipc_channel(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """Return a ``ppm_ipc`` channel in a directory of this test alone."""
    monkeypatch.setenv('PPM_CAN_IPC_DIR', str(tmp_path))
    return f'open-bus-{os.getpid()}'


def test_missing_socketcan_channel_names_it_and_how_to_bring_it_up() -> None:
    """A channel that does not exist: BusOpenError naming it, with the `ip link` command."""
    with pytest.raises(BusOpenError, match='ppmnosuch0') as raised:
        open_bus('socketcan', 'ppmnosuch0', 1_000_000)
    error = raised.value
    assert isinstance(error, CanBusError) and not isinstance(error, can.CanError)
    assert str(error).startswith('cannot open CAN bus socketcan/ppmnosuch0: ')
    assert (error.interface, error.channel) == ('socketcan', 'ppmnosuch0')
    assert error.hint == ' (is it up?  `ip link set ppmnosuch0 up type can bitrate 1000000`)'
    assert str(error).endswith(error.hint) and error.reason in str(error)


def test_missing_vcan_says_how_to_create_it() -> None:
    """For a vcan channel the hint is the modprobe / ip link add sequence."""
    with pytest.raises(BusOpenError) as raised:
        open_bus('socketcan', 'vcan97')
    assert 'ip link add vcan97 type vcan' in raised.value.hint


def test_unknown_interface_has_no_hint() -> None:
    """An interface python-can does not know is an open error too, without a hint."""
    with pytest.raises(BusOpenError, match='ppm_nosuch_interface') as raised:
        open_bus('ppm_nosuch_interface', 'x')
    assert raised.value.hint == ''


def test_bitrate_only_for_interfaces_that_take_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """No bitrate for socketcan and virtual (`ip link` sets it); others get it when given."""
    seen: Dict[str, Dict[str, object]] = {}

    def fake_bus(**kwargs: object) -> str:
        seen[str(kwargs['interface'])] = kwargs
        return 'bus'

    monkeypatch.setattr(can, 'Bus', fake_bus)
    for interface in ('socketcan', 'virtual', 'pcan', 'kvaser'):
        assert open_bus(interface, 'ch', 500_000 if interface != 'kvaser' else None) == 'bus'
    assert 'bitrate' not in seen['socketcan'] and 'bitrate' not in seen['virtual']
    assert seen['pcan']['bitrate'] == 500_000
    assert 'bitrate' not in seen['kvaser']


def test_send_only_socketcan_gets_an_empty_kernel_filter(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """receive=False: no filter entry, so the kernel queues nothing for the endpoint."""
    seen: Dict[str, object] = {}
    monkeypatch.setattr(can, 'Bus', lambda **kwargs: seen.update(kwargs))
    open_bus('socketcan', 'vcan0', receive=False)
    assert seen['can_filters'] == [] and 'receive' not in seen


def test_send_only_ipc_endpoint_receives_nothing(ipc_channel: str) -> None:
    """A send-only ppm_ipc endpoint reaches the others; theirs never reach it."""
    listener = open_bus('ppm_ipc', ipc_channel)
    sender = open_bus('ppm_ipc', ipc_channel, bitrate=1_000_000, receive=False)
    try:
        assert isinstance(sender, ipc_bus.IpcBus)
        assert any(name.endswith('-tx') for name in ipc_bus.list_peers(ipc_channel))
        sender.send(can.Message(arbitration_id=0x080, data=b'', is_extended_id=False))
        received = listener.recv(2.0)
        assert received is not None and received.arbitration_id == 0x080
        listener.send(can.Message(arbitration_id=0x181, data=b'\x01', is_extended_id=False))
        assert sender.recv(0.2) is None
    finally:
        sender.shutdown()
        listener.shutdown()
