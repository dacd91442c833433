"""The drive profiles on the bus: what a strict fake refuses, answers late or does by itself.

Each test talks to a fake drive through a plain canopen ``RemoteNode`` (an SDO client and NMT
master written by others), so the behaviour is the one on the wire.
"""

import dataclasses
import struct
import time
from typing import Iterator

import can
import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError
import pytest

from ppm_driver.config_paths import find_config
from ppm_driver.fake_drives import (DEFAULT_PROFILE, FakeDriveConfigError, FakeDriveSet,
                                    get_profile, PROFILES)
from support.can_capture import Capture, wait_for_nmt_state, wait_until

EDS = str(find_config('ppm_fake_drive.eds'))
NODE_ID = 1
ABORT_DOES_NOT_EXIST, ABORT_READ_ONLY = 0x06020000, 0x06010002
ABORT_VALUE_RANGE, ABORT_DEVICE_STATE = 0x06090030, 0x08000022


@pytest.fixture
def network(channel: str) -> Iterator[canopen.Network]:
    """Yield a canopen network of our own on the test's channel."""
    net = canopen.Network()
    net.connect(interface='virtual', channel=channel)
    yield net
    net.disconnect()


def remote(network: canopen.Network) -> canopen.RemoteNode:
    """Return a RemoteNode for the fake drive, with a heartbeat every 50 ms."""
    node = canopen.RemoteNode(NODE_ID, EDS)
    node.sdo.RESPONSE_TIMEOUT = 0.5
    network.add_node(node)
    node.sdo[0x1017].raw = 50
    return node


def abort_code(action) -> int:
    """Run ``action``; return the SDO abort code it raised."""
    with pytest.raises(SdoAbortedError) as raised:
        action()
    return raised.value.code


def test_registry_default_and_unknown_profile() -> None:
    """The default profile is a strict one; an unknown name is refused naming the known."""
    assert DEFAULT_PROFILE == 'strict' and get_profile(None) is PROFILES['strict']
    assert {'strict', 'permissive', 'rpm_units', 'minimal_objects', 'self_starting'} <= set(
        PROFILES)
    assert get_profile(PROFILES['rpm_units']) is PROFILES['rpm_units']
    with pytest.raises(FakeDriveConfigError, match='permissive'):
        get_profile('lenient')


def test_strict_boots_with_valid_factory_pdos_and_guards_them(
        channel: str, network: canopen.Network) -> None:
    """Factory RPDO1/TPDO1 valid (remote requests allowed); mapping while valid refused."""
    with FakeDriveSet(channel, [NODE_ID]) as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network)
        assert node.sdo[0x1400][1].raw == 0x201                      # valid: bit 31 = 0
        assert node.sdo[0x1600][0].raw == 1 and node.sdo[0x1600][1].raw == 0x60400010
        assert node.sdo[0x1800][1].raw == 0x181                      # valid, RTR allowed
        assert node.sdo[0x1A00][1].raw == 0x60410010
        assert abort_code(lambda: setattr(node.sdo[0x1600][0], 'raw', 0)) == ABORT_DEVICE_STATE
        assert abort_code(lambda: setattr(node.sdo[0x1400][1], 'raw', 0x301)) \
            == ABORT_VALUE_RANGE
        node.sdo[0x1800][1].raw = 0xC0000181                         # invalid: then allowed
        node.sdo[0x1A00][0].raw = 0
        node.sdo[0x1A00][1].raw = 0x60640020
        node.sdo[0x1A00][0].raw = 1
        node.sdo[0x1800][1].raw = 0x181                              # RTR allowed: taken
        assert node.sdo[0x1A00][1].raw == 0x60640020


def test_drive_without_remote_requests_refuses_a_tpdo_that_allows_them(
        channel: str, network: canopen.Network) -> None:
    """tpdo_rtr_refused: factory TPDO1 without RTR, a COB-ID with bit 30 = 0 aborts."""
    no_rtr = dataclasses.replace(PROFILES['strict'], name='no_rtr', tpdo_rtr_refused=True)
    with FakeDriveSet(channel, [NODE_ID], profile=no_rtr) as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network)
        assert node.sdo[0x1800][1].raw == 0x40000181
        node.sdo[0x1800][1].raw = 0xC0000181
        assert abort_code(lambda: setattr(node.sdo[0x1800][1], 'raw', 0x181)) \
            == ABORT_VALUE_RANGE
        node.sdo[0x1800][1].raw = 0x40000181
        assert node.sdo[0x1800][1].raw == 0x40000181


def test_strict_refuses_pdo_configuration_in_operational(
        channel: str, network: canopen.Network) -> None:
    """In NMT OPERATIONAL a strict drive refuses PDO parameters (0x08000022); permissive not."""
    for profile, refused in (('strict', True), ('permissive', False)):
        with FakeDriveSet(channel, [NODE_ID], profile=profile) as fakes:
            assert fakes.wait_booted(2.0)
            node = remote(network)
            node.nmt.state = 'OPERATIONAL'
            assert wait_for_nmt_state(node, 'OPERATIONAL', 2.0) == 'OPERATIONAL'
            write = lambda: setattr(node.sdo[0x1401][1], 'raw', 0x80000302)  # noqa: E731
            if refused:
                assert abort_code(write) == ABORT_DEVICE_STATE
            else:
                write()
            network.nodes.pop(NODE_ID)


def test_strict_aborts_modes_it_does_not_support(
        channel: str, network: canopen.Network) -> None:
    """0x6060 = 7 (not in 0x6502) aborts 0x06090030; 8 is taken and shown in 0x6061 later."""
    with FakeDriveSet(channel, [NODE_ID]) as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network)
        assert node.sdo[0x6502].raw & 0x80 and not node.sdo[0x6502].raw & 0x40
        assert abort_code(lambda: setattr(node.sdo[0x6060], 'raw', 7)) == ABORT_VALUE_RANGE
        node.sdo[0x6060].raw = 8
        assert wait_until(lambda: node.sdo[0x6061].raw == 8, 1.0)


def test_strict_answers_sdo_late_and_not_in_stopped(
        channel: str, network: canopen.Network) -> None:
    """Every SDO answer takes at least 2 ms; in NMT STOPPED there is none at all."""
    with FakeDriveSet(channel, [NODE_ID]) as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network)
        took = []
        for _ in range(10):
            begin = time.perf_counter()
            node.sdo[0x6041].raw
            took.append(time.perf_counter() - begin)
        assert min(took) >= 0.002
        node.nmt.state = 'STOPPED'
        assert wait_for_nmt_state(node, 'STOPPED', 2.0) == 'STOPPED'
        node.sdo.RESPONSE_TIMEOUT = 0.3
        with pytest.raises(SdoCommunicationError):
            node.sdo[0x6041].raw
        node.nmt.state = 'PRE-OPERATIONAL'
        assert wait_until(lambda: fakes[NODE_ID].nmt_state == 'PRE-OPERATIONAL', 1.0)
        node.sdo.RESPONSE_TIMEOUT = 0.5
        assert node.sdo[0x1000].raw == 0x00020192


def test_optional_objects_absent_or_read_only(channel: str, network: canopen.Network) -> None:
    """minimal_objects lacks what real drives lack; rpm_units fixes 0x60C2:02, reports rpm."""
    assert PROFILES['minimal_objects'].absent_objects == {
        0x607C, 0x607F, 0x60C2, 0x603F, 0x60A9}                 # 0x1016: see Copley's file
    with FakeDriveSet(channel, [NODE_ID], profile='minimal_objects') as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network)
        for index in (0x607C, 0x607F, 0x603F, 0x60A9):
            assert abort_code(lambda: node.sdo[index].raw) == ABORT_DOES_NOT_EXIST, hex(index)
        assert abort_code(lambda: node.sdo[0x60C2][1].raw) == ABORT_DOES_NOT_EXIST
        assert abort_code(lambda: setattr(node.sdo[0x607F], 'raw', 1000)) \
            == ABORT_DOES_NOT_EXIST
        node.sdo[0x60C5].raw = 1000                    # present on every drive's file
        node.sdo[0x6066].raw = 10
        assert node.sdo[0x60C5].raw == 1000 and node.sdo[0x6066].raw == 10
        network.nodes.pop(NODE_ID)
    with FakeDriveSet(channel, [NODE_ID], profile='rpm_units') as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network)
        assert node.sdo[0x60C2][2].raw == -3
        assert abort_code(lambda: setattr(node.sdo[0x60C2][2], 'raw', -3)) == ABORT_READ_ONLY
        assert node.sdo[0x60A9].raw == 0x00B44700


def test_unit_factors_and_the_axis_keys_they_need() -> None:
    """rpm: counts per revolution / 60 for both; Copley-like 0.1 counts/s and 10 counts/s^2."""
    rpm = PROFILES['rpm_units']
    assert rpm.counts_per_velocity_unit == rpm.counts_per_acceleration_unit == 4096 / 60
    assert rpm.servo_axis_keys() == {'velocity_unit': 'rpm', 'acceleration_unit': 'rpm/s',
                                     'counts_per_revolution': 4096}
    copley_like = dataclasses.replace(PROFILES['strict'], velocity_unit_counts=0.1,
                                      acceleration_unit_counts=10.0)
    assert (copley_like.counts_per_velocity_unit, copley_like.counts_per_acceleration_unit) \
        == (0.1, 10.0)
    assert copley_like.servo_axis_keys() == {'velocity_unit': '0.1 counts/s',
                                             'acceleration_unit': '10 counts/s^2'}
    assert PROFILES['strict'].servo_axis_keys() == {}


def test_self_starting_drive_goes_operational_by_itself(
        channel: str, network: canopen.Network) -> None:
    """After its boot-up message the drive is in NMT OPERATIONAL without an NMT start."""
    with FakeDriveSet(channel, [NODE_ID], profile='self_starting') as fakes:
        assert fakes.wait_booted(2.0)
        node = remote(network)
        assert wait_for_nmt_state(node, 'OPERATIONAL', 2.0) == 'OPERATIONAL'
        node.nmt.state = 'PRE-OPERATIONAL'
        assert wait_for_nmt_state(node, 'PRE-OPERATIONAL', 2.0) == 'PRE-OPERATIONAL'


def test_transport_lag_answers_sync_with_the_values_before_the_rpdo(
        channel: str, network: canopen.Network, capture: Capture) -> None:
    """With the lag, the TPDO after an RPDO + SYNC still shows the old state; then the new."""
    lagging = dataclasses.replace(PROFILES['permissive'], name='lagging', transport_lag=True)
    shown = {}
    for profile in (PROFILES['permissive'], lagging):
        with FakeDriveSet(channel, [NODE_ID], profile=profile) as fakes:
            assert fakes.wait_booted(2.0)
            node = remote(network)
            node.pdo.read()
            node.tpdo[1].clear()
            node.tpdo[1].add_variable(0x6041)
            node.tpdo[1].trans_type, node.tpdo[1].enabled = 1, True
            node.rpdo[1].clear()
            node.rpdo[1].add_variable(0x6040)
            node.rpdo[1].trans_type, node.rpdo[1].enabled = 1, True
            node.pdo.save()
            node.nmt.state = 'OPERATIONAL'
            assert wait_for_nmt_state(node, 'OPERATIONAL', 2.0) == 'OPERATIONAL'
            capture.restart()
            network.send_message(0x201, struct.pack('<H', 0x0006))     # shutdown
            for _ in range(2):
                network.sync.transmit()
                time.sleep(0.05)
            words = [int.from_bytes(f.data, 'little') for f in capture.frames()
                     if f.can_id == 0x181]
            shown[profile.name] = [word & 0x6F for word in words]
            network.nodes.pop(NODE_ID)
    assert shown['permissive'] == [0x21, 0x21]          # READY TO SWITCH ON at once
    assert [word & 0x4F for word in shown['lagging']][:1] == [0x40]   # still SWITCH ON DIS.
    assert shown['lagging'][1] == 0x21


def test_emcy_warning_keeps_the_drive_operational(channel: str, capture: Capture) -> None:
    """An EMCY_WARNING injection sends EMCY 0x8120 and changes no state."""
    with FakeDriveSet(channel, [NODE_ID]) as fakes:
        assert fakes.wait_booted(2.0)
        before = fakes[NODE_ID].state
        fakes.inject_fault(NODE_ID, 'emcy_warning')
        assert wait_until(lambda: any(f.can_id == 0x081 and f.data[:2] == b'\x20\x81'
                                      for f in capture.frames()), 1.0)
        assert fakes[NODE_ID].state is before and fakes[NODE_ID].error_code == 0


def test_set_refuses_a_bus_that_cannot_open() -> None:
    """A missing interface raises the fake drives' own error, with the reason."""
    from ppm_driver.fake_drives import FakeBusError
    with pytest.raises(FakeBusError, match='ppmnosuch0'):
        FakeDriveSet('ppmnosuch0', [1], interface='socketcan')
    assert issubclass(FakeBusError, Exception) and not issubclass(FakeBusError, can.CanError)
