"""canopen's own CiA 402 master (``BaseNode402``) drives the fake drive, for every profile.

An independent master, written by others, checks that the fake is a CiA 402 slave and not a
mirror of our master: it maps the PDOs with canopen's CiA 301 procedure, starts SYNC and a
periodic RPDO, switches to cyclic synchronous position mode, enables, follows a ramp of
targets, makes a quick stop during motion (QUICK STOP ACTIVE must be visible to it), and
resets a fault, against every profile and against fakes built from the vendors' files (read
by BaseNode402 too).  It also homes with method 35 and finds the home offset.
"""

from typing import Iterator, Union

import canopen
from canopen.profiles.p402 import BaseNode402
import pytest

from ppm_driver.config_paths import find_config
from ppm_driver.device_file import load_object_dictionary
from ppm_driver.fake_drives import DriveProfile, FakeDriveSet, FaultKind, PROFILES
from support.can_capture import wait_for_nmt_state, wait_until
from support.vendor_files import COPLEY, EPOS4, vendor_file

EDS = str(find_config('ppm_fake_drive.eds'))
NODE_ID = 1
#: The vendors' files of ../shared/drives a fake is built from.
VENDOR_FILES = (EPOS4, COPLEY)
#: SYNC and RPDO period [s] (slow enough for a loaded machine).
PERIOD_S = 0.004
#: Generous state-change timeouts for BaseNode402 on a shared machine [s].
STATE_TIMEOUT_S = 2.0
#: A ramp of the target [counts] and its length [cycles].
RAMP_COUNTS, RAMP_CYCLES = 20_000, 100


@pytest.fixture
def network(channel: str) -> Iterator[canopen.Network]:
    """Yield a canopen network of our own on the test's channel."""
    net = canopen.Network()
    net.connect(interface='virtual', channel=channel)
    yield net
    net.sync.stop()
    net.disconnect()


def bring_up(network: canopen.Network, drive_profile: DriveProfile,
             dictionary: Union[str, canopen.ObjectDictionary] = EDS) -> BaseNode402:
    """Pre-operational, parameters, PDO mapping by canopen, NMT start, SYNC and RPDO running.

    ``dictionary`` is the drive's object dictionary as the master knows it.
    """
    node = BaseNode402(NODE_ID, dictionary)
    network.add_node(node)
    for name in ('TIMEOUT_SWITCH_STATE_SINGLE', 'TIMEOUT_RESET_FAULT', 'TIMEOUT_SWITCH_OP_MODE',
                 'TIMEOUT_CHECK_TPDO'):
        setattr(node, name, STATE_TIMEOUT_S)
    node.TIMEOUT_SWITCH_STATE_FINAL = 2 * STATE_TIMEOUT_S
    node.nmt.state = 'PRE-OPERATIONAL'        # a self-starting drive is operational by now
    node.sdo[0x1017].raw = 50                 # heartbeat every 50 ms
    assert wait_for_nmt_state(node, 'PRE-OPERATIONAL', 2.0) == 'PRE-OPERATIONAL'
    per_unit = drive_profile.counts_per_acceleration_unit
    node.sdo[0x6085].raw = round(200_000 / per_unit)     # quick stop ramp 0.2 m/s^2
    node.sdo[0x605A].raw = 2      # quick stop: ramp, then SWITCH ON DISABLED (EPOS4's is 6)
    if 0x60C2 in node.object_dictionary and 0x60C2 not in drive_profile.absent_objects:
        node.sdo[0x60C2][1].raw = round(PERIOD_S * 1000)     # interpolation period [ms]
    node.pdo.read()
    tpdo, rpdo = node.tpdo[1], node.rpdo[1]
    tpdo.clear()
    for index in (0x6041, 0x6064, 0x6061):
        tpdo.add_variable(index)
    tpdo.trans_type, tpdo.enabled, tpdo.rtr_allowed = 1, True, False
    rpdo.clear()
    for index in (0x6040, 0x607A):
        rpdo.add_variable(index)
    rpdo.trans_type, rpdo.enabled = 1, True
    for maps in (node.tpdo, node.rpdo):
        for number in maps.map:
            if number != 1:
                maps[number].enabled = False
    node.pdo.save()
    node.nmt.state = 'OPERATIONAL'
    network.sync.start(PERIOD_S)
    rpdo.start(PERIOD_S)
    node.setup_402_state_machine(read_pdos=False)
    return node


def position(node: BaseNode402) -> int:
    """Return the position actual value of the latest TPDO [counts]."""
    node.check_statusword()
    return node.tpdo_values[0x6064]


def hold(node: BaseNode402) -> int:
    """Make the target the actual position (before enabling); return it."""
    here = position(node)
    node.rpdo[1][0x607A].raw = here
    node.check_statusword()
    return here


def ramp(node: BaseNode402, start: int, cycles: int = RAMP_CYCLES) -> None:
    """Send targets from ``start`` up by RAMP_COUNTS over ``cycles`` cycles."""
    for step in range(1, cycles + 1):
        node.rpdo[1][0x607A].raw = start + RAMP_COUNTS * step // RAMP_CYCLES
        node.check_statusword()


def enable_move_stop_reset(fakes: FakeDriveSet, node: BaseNode402) -> None:
    """Enable, CSP ramp, quick stop seen mid-motion, fault reset back to OPERATION ENABLED."""
    try:
        node.op_mode = 'CYCLIC SYNCHRONOUS POSITION'
        assert node.op_mode == 'CYCLIC SYNCHRONOUS POSITION'
        start = hold(node)
        node.state = 'OPERATION ENABLED'
        ramp(node, start)
        goal = start + RAMP_COUNTS      # the periodic RPDO is not locked to SYNC: settle
        assert wait_until(lambda: abs(position(node) - goal) <= 1
                          and abs(fakes[NODE_ID].position - goal) <= 1, 2.0)
        # Quick stop while moving: BaseNode402 waits until it sees QUICK STOP ACTIVE.
        ramp(node, start + RAMP_COUNTS, cycles=RAMP_CYCLES // 2)
        node.state = 'QUICK STOP ACTIVE'
        assert wait_until(lambda: node.state == 'SWITCH ON DISABLED', STATE_TIMEOUT_S)
        # A fault, then canopen's fault reset brings it back to OPERATION ENABLED.
        hold(node)
        node.state = 'OPERATION ENABLED'
        fakes.inject_fault(NODE_ID, FaultKind.EMCY_FAULT)
        assert wait_until(lambda: node.is_faulted(), STATE_TIMEOUT_S)
        has_error_code = fakes.profile.file_dictionary or 0x603F not in \
            fakes.profile.absent_objects
        if has_error_code:
            assert node.sdo[0x603F].raw == 0x2310
        node.reset_from_fault()
        assert node.state == 'OPERATION ENABLED'
        if has_error_code:
            assert node.sdo[0x603F].raw == 0
    finally:
        node.rpdo[1].stop()


@pytest.mark.parametrize('profile', sorted(PROFILES))
def test_basenode402_enables_moves_stops_and_resets(
        profile: str, channel: str, network: canopen.Network) -> None:
    """Enable, CSP ramp, quick stop seen mid-motion, fault reset back to OPERATION ENABLED."""
    with FakeDriveSet(channel, [NODE_ID], profile=profile) as fakes:
        assert fakes.wait_booted(2.0)
        enable_move_stop_reset(fakes, bring_up(network, fakes.profile))


@pytest.mark.parametrize('name', VENDOR_FILES)
def test_basenode402_against_a_drive_built_from_a_vendor_file(
        name: str, channel: str, network: canopen.Network) -> None:
    """The same with a fake built from a vendor's file, BaseNode402 reading that file."""
    path = vendor_file(name)
    with FakeDriveSet(channel, [NODE_ID], drive_file=str(path)) as fakes:
        assert fakes.wait_booted(2.0)
        assert fakes[NODE_ID].nmt_state == 'PRE-OPERATIONAL'
        node = bring_up(network, fakes.profile, load_object_dictionary(path, NODE_ID))
        enable_move_stop_reset(fakes, node)


@pytest.mark.parametrize('method', [35, 37])
def test_basenode402_homing_on_current_position_sets_home_offset(
        method: int, channel: str, network: canopen.Network) -> None:
    """Home with methods 35/37 (CiA 402): the current position becomes the offset 0x607C."""
    with FakeDriveSet(channel, [NODE_ID], initial_positions={NODE_ID: 123_456}) as fakes:
        assert fakes.wait_booted(2.0)
        node = bring_up(network, PROFILES['strict'])
        try:
            node.sdo[0x607C].raw = -250_000
            node.sdo[0x6098].raw = method
            assert node.homing(timeout=5.0)
            assert position(node) == -250_000
            assert fakes[NODE_ID].physical_position == pytest.approx(123_456)
        finally:
            node.rpdo[1].stop()
