"""The simulation's bus: vcan claimed once per host, else a ppm_ipc channel of this process."""

import os
import pathlib
from types import SimpleNamespace

import pytest

from ppm_driver.nodes.sim import bus


def test_a_vcan_interface_is_claimed_once(tmp_path: pathlib.Path):
    """A second claim of the same interface fails until it is released."""
    name = f'vcan_test_{os.getpid()}'
    try:
        assert bus.claim_vcan(name, lock_dir=tmp_path)
        assert not bus.claim_vcan(name, lock_dir=tmp_path)
    finally:
        bus.release_vcan(name)
    assert bus.claim_vcan(name, lock_dir=tmp_path)
    bus.release_vcan(name)
    bus.release_vcan(name)                    # releasing what is not held: nothing happens


def test_the_ipc_channel_names_the_namespace_and_the_process():
    """One channel per namespace and process; odd characters become underscores."""
    assert bus.ipc_channel('/cell-2/a') == f'ppm_sim_cell_2_a_{os.getpid()}'
    assert bus.ipc_channel('/') == f'ppm_sim_root_{os.getpid()}'


def test_ppm_sim_bus_keeps_the_simulation_on_ppm_ipc(monkeypatch):
    """With PPM_SIM_BUS=ppm_ipc no vcan is looked at; the channel is this process's."""
    monkeypatch.setenv(bus.BUS_ENVIRONMENT, bus.IPC_INTERFACE)
    monkeypatch.setattr(bus, 'vcan_interfaces', lambda: pytest.fail('vcan looked at'))
    assert bus.simulation_bus('/ppm') == (bus.IPC_INTERFACE, bus.ipc_channel('/ppm'))
    assert bus.simulation_bus('/ppm', 'mine') == (bus.IPC_INTERFACE, 'mine')


def test_bus_parameters_choose_the_simulation_bus(monkeypatch):
    """bus.interface given: kept (ppm_ipc gets this process's channel); else the simulation's."""
    seen = []
    config = SimpleNamespace(channel='can0',
                             with_bus=lambda interface, channel: seen.append((interface, channel)))
    bus.simulation_config(config, {'bus.interface': 'ppm_ipc', 'bus.channel': ''}, '/ppm')
    bus.simulation_config(config, {'bus.interface': 'socketcan', 'bus.channel': ''}, '/ppm')
    monkeypatch.setattr(bus, 'simulation_bus', lambda namespace, channel: ('socketcan', 'vcan7'))
    bus.simulation_config(config, {'bus.interface': '', 'bus.channel': ''}, '/ppm')
    assert seen == [('ppm_ipc', bus.ipc_channel('/ppm')), ('socketcan', 'can0'),
                    ('socketcan', 'vcan7')]


def test_only_can_interfaces_that_are_up_count(monkeypatch, tmp_path: pathlib.Path):
    """/sys/class/net entries: type ARPHRD_CAN and the IFF_UP flag; others are left out."""
    for name, kind, flags in (('vcan0', bus.ARPHRD_CAN, '0x1'), ('vcan1', bus.ARPHRD_CAN, '0x0'),
                              ('vcan2', 1, '0x1')):
        (tmp_path / name).mkdir()
        (tmp_path / name / 'type').write_text(f'{kind}\n')
        (tmp_path / name / 'flags').write_text(f'{flags}\n')
    monkeypatch.setattr(bus.socket, 'socket', lambda *args: SimpleNamespace(close=lambda: None))
    assert bus.vcan_interfaces(tmp_path) == ['vcan0']
