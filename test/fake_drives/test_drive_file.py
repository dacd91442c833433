"""Fake drives built from the vendors' EDS/DCF files: the file's objects, limits, PDOs, units.

Each test talks to the fakes through a plain canopen ``RemoteNode`` reading the same file, so
what is checked is the behaviour on the wire.  The files are ``../shared/drives``; without
them the tests skip, saying so.
"""

import dataclasses
import os
import pathlib
import threading
from typing import Iterator

import canopen
from canopen.sdo import SdoAbortedError
import pytest

from ppm_driver.device_file import DeviceCapabilities, load_object_dictionary
from ppm_driver.fake_drives import cli as fake_cli
from ppm_driver.fake_drives import (FakeDriveConfigError, FakeDriveProcess, FakeDriveSet,
                                    PROFILES)
from ppm_driver.fake_drives.drive_file import si_velocity_counts
from support.can_capture import Capture, wait_for_nmt_state, wait_until
from support.vendor_files import COPLEY, EPOS4, vendor_file

NODE_IDS = (1, 2, 3)
ABORT_DOES_NOT_EXIST, ABORT_READ_ONLY = 0x06020000, 0x06010002
ABORT_VALUE_RANGE, ABORT_TOO_HIGH, ABORT_TOO_LOW = 0x06090030, 0x06090031, 0x06090032


@pytest.fixture
def network(channel: str) -> Iterator[canopen.Network]:
    """Yield a canopen network of our own on the test's channel."""
    net = canopen.Network()
    net.connect(interface='virtual', channel=channel)
    yield net
    net.disconnect()


def remote(network: canopen.Network, path: str, node_id: int) -> canopen.RemoteNode:
    """Return a RemoteNode of ``node_id`` that reads the vendor's file."""
    node = canopen.RemoteNode(node_id, load_object_dictionary(path, node_id))
    node.sdo.RESPONSE_TIMEOUT = 0.5
    network.add_node(node)
    return node


def abort_code(action) -> int:
    """Run ``action``; return the SDO abort code it raised."""
    with pytest.raises(SdoAbortedError) as raised:
        action()
    return raised.value.code


@pytest.mark.parametrize('name, pdos, mapping_entries', [(EPOS4, 4, 12), (COPLEY, 8, 8)])
def test_fake_has_the_files_objects_and_pdos(name: str, pdos: int, mapping_entries: int,
                                             channel: str, network: canopen.Network,
                                             capture: Capture) -> None:
    """Same objects as the file, its PDO counts and mapping sizes; boots to pre-operational."""
    path = str(vendor_file(name))
    capabilities = DeviceCapabilities.from_file(path, 2)
    assert capabilities.pdo_count(receive=True) == capabilities.pdo_count(receive=False) == pdos
    with FakeDriveSet(channel, NODE_IDS, drive_file=path) as fakes:
        assert fakes.wait_booted(2.0)
        assert set(fakes[2].node.object_dictionary.indices) == set(
            capabilities.dictionary.indices)
        assert len(fakes[2].node.tpdo.map) == len(fakes[2].node.rpdo.map) == pdos
        node = remote(network, path, 2)
        node.sdo[0x1017].raw = 50                                # heartbeat every 50 ms
        assert wait_for_nmt_state(node, 'PRE-OPERATIONAL', 2.0) == 'PRE-OPERATIONAL'
        assert any(f.can_id == 0x702 and f.data == b'\x00' for f in capture.frames())
        assert node.sdo[0x1800][1].raw & 0x7FF == 0x182         # this node's TPDO1
        assert node.sdo[0x6502].raw == capabilities.supported_modes()
        node.sdo[0x1800][1].raw = node.sdo[0x1800][1].raw | 1 << 31      # PDO invalid
        node.sdo[0x1A00][0].raw = 0
        for sub in range(1, mapping_entries + 1):
            node.sdo[0x1A00][sub].raw = 0x60410010
        assert abort_code(lambda: setattr(node.sdo[0x1A00][0], 'raw', mapping_entries + 1)) \
            == ABORT_TOO_HIGH                                    # more entries than the file
        node.sdo[0x1A00][0].raw = 4                              # 64 bits: fits
        assert node.sdo[0x1A00][0].raw == 4
        assert not fakes.profile.tpdo_rtr_refused and fakes.profile.file_dictionary


def test_epos4_limits_access_and_unit(channel: str, network: canopen.Network) -> None:
    """EPOS4: 0x6066 only 0, 0x607F 1..50000, no 0x607C, 0x60C2:02 writable, rpm from 0x60A9."""
    path = str(vendor_file(EPOS4))
    profile = dataclasses.replace(PROFILES['strict'], counts_per_revolution=3200)
    with FakeDriveSet(channel, [1], drive_file=path, profile=profile) as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network, path, 1)
        assert abort_code(lambda: setattr(node.sdo[0x6066], 'raw', 10)) == ABORT_TOO_HIGH
        node.sdo[0x6066].raw = 0
        assert abort_code(lambda: setattr(node.sdo[0x607F], 'raw', 0)) == ABORT_TOO_LOW
        assert abort_code(lambda: setattr(node.sdo[0x607F], 'raw', 50001)) == ABORT_TOO_HIGH
        node.sdo[0x607F].raw = 3000
        assert fakes[1].parameter(0x607F) == 3000
        assert abort_code(lambda: node.sdo.upload(0x607C, 0)) == ABORT_DOES_NOT_EXIST
        assert abort_code(lambda: node.sdo.download(0x607C, 0, b'\0\0\0\0')) \
            == ABORT_DOES_NOT_EXIST
        assert abort_code(lambda: node.sdo.download(0x6064, 0, b'\0\0\0\0')) == ABORT_READ_ONLY
        assert abort_code(lambda: setattr(node.sdo[0x60C2][1], 'raw', 101)) == ABORT_TOO_HIGH
        node.sdo[0x60C2][2].raw = -4                             # writable on EPOS4
        assert node.sdo[0x60C2][2].raw == -4
        assert node.sdo[0x605A].raw == 6                         # the file's default
        assert node.sdo[0x60A9].raw == 0x00B44700
        assert abort_code(lambda: setattr(node.sdo[0x60A9], 'raw', 0x00B44703)) \
            == ABORT_VALUE_RANGE                                 # the fake's unit is the file's
        assert fakes.profile.velocity_in_rpm
        assert fakes.profile.counts_per_velocity_unit == pytest.approx(3200 / 60)
        assert fakes.profile.servo_axis_keys()['velocity_unit'] == 'rpm'


def test_copley_guarding_instead_of_heartbeat_and_neutral_values(
        channel: str, network: canopen.Network) -> None:
    """Copley: no 0x1016 but 0x100C/0x100D; TPDO1 allows RTR; objects without default answer."""
    path = str(vendor_file(COPLEY))
    units = dataclasses.replace(PROFILES['strict'], velocity_unit_counts=0.1,
                                acceleration_unit_counts=10.0)
    with FakeDriveSet(channel, [3], drive_file=path, profile=units) as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network, path, 3)
        assert abort_code(lambda: node.sdo.download(0x1016, 1, b'\xd0\x07\x7f\x00')) \
            == ABORT_DOES_NOT_EXIST
        node.sdo[0x100C].raw = 100
        node.sdo[0x100D].raw = 3
        assert (node.sdo[0x100C].raw, node.sdo[0x100D].raw) == (100, 3)
        assert node.sdo[0x1800][1].raw == 0x183                  # valid, RTR allowed
        assert node.sdo[0x605A].raw == 2                         # no default: CiA 402's
        assert node.sdo[0x607F].raw == 0xFFFFFFFF                # no default: no limit
        assert abort_code(lambda: setattr(node.sdo[0x1600][0], 'raw', 9)) \
            == ABORT_TOO_HIGH                                    # 8 entries at most
        assert fakes.profile.si_unit_velocity is None
        assert abort_code(lambda: node.sdo.upload(0x60A9, 0)) == ABORT_DOES_NOT_EXIST
        fakes[3].model.velocity = 1000.0                         # counts/s
        assert fakes[3].model.velocity_actual() == 10_000        # 0.1 counts/s
        assert fakes.profile.counts_per_acceleration_unit == 10.0


def test_revolution_units_of_0x60a9() -> None:
    """rpm, rev/s and their prefixes in counts/s; other position units are not known."""
    assert si_velocity_counts(0x00B44700, 4096) == pytest.approx(4096 / 60)
    assert si_velocity_counts(0xFDB44700, 4096) == pytest.approx(4096 / 60 / 1000)
    assert si_velocity_counts(0x00B40300, 1000) == pytest.approx(1000)
    assert si_velocity_counts(0x00010300, 1000) is None


def test_unloadable_file_is_one_line_naming_the_file(tmp_path, channel: str) -> None:
    """A file canopen cannot load: FakeDriveConfigError with the file and the line."""
    text = vendor_file(COPLEY).read_text(encoding='latin-1')
    broken = tmp_path / 'broken.eds'
    broken.write_text(text.replace('DataType=6', 'DataType=six', 1), encoding='latin-1')
    line = next(number for number, content in enumerate(
        broken.read_text(encoding='latin-1').splitlines(), 1) if content == 'DataType=six')
    with pytest.raises(FakeDriveConfigError) as raised:
        FakeDriveSet(channel, [1], drive_file=str(broken))
    message = str(raised.value)
    assert '\n' not in message and f'{broken}:{line}' in message


def test_cli_builds_drives_from_a_file(channel: str, capture: Capture,
                                       capsys: pytest.CaptureFixture) -> None:
    """ppm-fake-drive --drive-file: the ready line names the product; the drive boots."""
    path = str(vendor_file(EPOS4))
    code = []
    thread = threading.Thread(target=lambda: code.append(fake_cli.main(
        ['--interface', 'virtual', '--channel', channel, '--node-id', '4', '--duration', '0.5',
         '--drive-file', path, '--counts-per-revolution', '3200'])))
    thread.start()
    thread.join(10.0)
    assert code == [0]
    assert 'profile strict (maxon motor ag EPOS4 Module 50/15)' in capsys.readouterr().out
    assert any(f.can_id == 0x704 and f.data == b'\x00' for f in capture.frames())


def test_process_built_from_a_file_in_the_vendors_units(tmp_path: pathlib.Path) -> None:
    """FakeDriveProcess(drive_file=..., units=...): the child's drives are Copley's, 0.1/10."""
    path = str(vendor_file(COPLEY))
    process = FakeDriveProcess(
        'ppm_ipc', f'fake-file-{os.getpid()}', [1, 2], drive_file=path,
        units={'velocity-unit-counts': 0.1, 'acceleration-unit-counts': 10},
        env=dict(os.environ, PPM_CAN_IPC_DIR=str(tmp_path)))
    try:
        status = process.status()
        assert 'Copley Controls Corp. Accelnet' in status['profile']
        assert (status['counts_per_velocity_unit'], status['counts_per_acceleration_unit']) \
            == (0.1, 10.0)
        assert wait_until(lambda: [process.status()['drives'][n]['nmt'] for n in ('1', '2')]
                          == ['PRE-OPERATIONAL'] * 2, 5.0)
    finally:
        process.close()
