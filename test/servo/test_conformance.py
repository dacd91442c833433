"""Conformance matrix: the master against every drive profile, with the frames checked.

For each profile of :data:`ppm_driver.fake_drives.PROFILES`: configure, enable, CSP motion,
quick stop, a drive fault, reset, enable again, disable, on the virtual bus, while a third
endpoint records every frame.  Then the frames are checked against CiA 301 / CiA 402: the
bring-up order of each drive (NMT reset, boot-up, NMT pre-operational, SDO configuration, NMT
start, RPDOs), no PDO configuration after NMT start, TPDO COB-IDs written without remote
requests (bit 30), no SYNC pair closer than half a period, at most one RPDO1 per drive per
cycle (exactly one once it exchanges PDOs), and every enable starting from the actual position.
"""

import struct
from typing import List, Optional

import pytest

from ppm_driver.fake_drives import FakeDriveSet, FaultKind, PROFILES
from ppm_driver.servo import DriveSystem, FaultCause, ServoConfig, State
from ppm_driver.cia402.profile import StatusBit
from ppm_driver.servo.cli import trapezoid
from support.can_capture import Capture, Frame, wait_until
from .vcan_scenarios import NODE_IDS, profile_config, TEST_TIME_SCALE

#: Longest wait for a state or a fault in these tests [s].
WAIT_S = 3.0 * TEST_TIME_SCALE
#: Moves of the three axes [m] and their speed [m/s] and acceleration [m/s^2].
MOVE_BY = (0.02, -0.015, 0.025)
SPEED, ACCELERATION = 0.05, 0.5
#: Largest distance from the target after a move [m].
TOLERANCE = 0.0005
#: CiA 301 command specifiers.
NMT_RESET_NODE, NMT_ENTER_PRE_OPERATIONAL, NMT_START = 0x81, 0x80, 0x01
ENABLE_OPERATION = 0x000F
QUICK_STOP_ACTIVE_CODING = (0x6F, 0x07)


def states(system: DriveSystem) -> List[str]:
    """Return the CiA 402 state names of the three axes."""
    return [axis.state for axis in system.status().axes]


def stream_move(system: DriveSystem, config: ServoConfig, offsets: tuple) -> list:
    """Stream a trapezoid move of every axis by ``offsets`` [m]; return the targets."""
    start = system.actual_positions()
    targets = [p + d for p, d in zip(start, offsets)]
    paths = [list(trapezoid(s, g, SPEED, ACCELERATION, config.cycle_time))
             for s, g in zip(start, targets)]
    for step in range(max(len(path) for path in paths)):
        system.wait_for_cycle(1.0)
        system.send_setpoints([path[min(step, len(path) - 1)] for path in paths])
    assert wait_until(lambda: all(abs(a - t) < TOLERANCE for a, t in
                                  zip(system.actual_positions(), targets)), WAIT_S)
    return targets


def index_of(frames: List[Frame], predicate, start: int = 0) -> Optional[int]:
    """Return the index of the first frame from ``start`` that matches, or None."""
    return next((i for i in range(start, len(frames)) if predicate(frames[i])), None)


def sdo_index(frame: Frame) -> int:
    """Return the object index an SDO request frame addresses."""
    return frame.data[1] | frame.data[2] << 8


def is_download(frame: Frame) -> bool:
    """Whether an SDO request is a download (initiate download, command 0x2x)."""
    return frame.data[0] & 0xE0 == 0x20


def check_bringup_order(frames: List[Frame], node: int) -> None:
    """NMT reset, boot-up, NMT pre-operational, SDO, NMT start, RPDO1 of one drive, in order."""
    reset = index_of(frames, lambda f: f.can_id == 0 and f.data == bytes([NMT_RESET_NODE, node]))
    assert reset is not None, 'no NMT reset node'
    boot = index_of(frames, lambda f: f.can_id == 0x700 + node and f.data == b'\x00', reset)
    pre_operational = index_of(frames, lambda f: f.can_id == 0 and f.data == bytes(
        [NMT_ENTER_PRE_OPERATIONAL, node]), reset)
    first_sdo = index_of(frames, lambda f: f.can_id == 0x600 + node, reset)
    start = index_of(frames, lambda f: f.can_id == 0 and f.data == bytes([NMT_START, node]),
                     reset)
    first_rpdo = index_of(frames, lambda f: f.can_id == 0x200 + node, reset)
    order = [reset, boot, pre_operational, first_sdo, start, first_rpdo]
    assert None not in order and order == sorted(order), order
    late = [hex(sdo_index(f)) for f in frames[start:] if f.can_id == 0x600 + node
            and is_download(f) and 0x1400 <= sdo_index(f) <= 0x1BFF]
    assert not late, f'PDO parameters written after NMT start: {late}'


def check_tpdo_cob_ids(frames: List[Frame], node: int) -> None:
    """Every valid TPDO COB-ID written has bit 30 set (no remote transmission request)."""
    written = [struct.unpack_from('<L', f.data, 4)[0] for f in frames
               if f.can_id == 0x600 + node and is_download(f)
               and 0x1800 <= sdo_index(f) <= 0x19FF and f.data[3] == 1]
    valid = [cob for cob in written if not cob & 1 << 31]
    assert valid and all(cob & 1 << 30 for cob in valid), [hex(c) for c in written]


def check_sync_and_rpdo_cycle(frames: List[Frame], cycle_time: float) -> None:
    """No two SYNCs closer than half a period; one RPDO1 per drive between two SYNCs."""
    syncs = [i for i, f in enumerate(frames) if f.can_id == 0x080]
    stamps = [frames[i].timestamp for i in syncs]
    shortest = min(b - a for a, b in zip(stamps, stamps[1:]))
    assert shortest >= 0.5 * cycle_time, f'SYNCs {shortest * 1e3:.3f} ms apart'
    for node in NODE_IDS:
        first = index_of(frames, lambda f: f.can_id == 0x200 + node)
        for begin, end in zip(syncs, syncs[1:]):
            count = sum(1 for f in frames[begin:end] if f.can_id == 0x200 + node)
            assert count <= 1, f'{count} RPDO1 to node {node} in one cycle'
            if begin > first:
                assert count == 1, f'no RPDO1 to node {node} in a cycle'


def check_enable_starts_at_actual(frames: List[Frame], node: int) -> int:
    """Each RPDO1 that first commands enable operation targets the last reported position."""
    position: Optional[int] = None
    previous_controlword = None
    enables = 0
    for frame in frames:
        if frame.can_id == 0x180 + node and len(frame.data) == 6:
            position = struct.unpack('<Hl', frame.data)[1]
        elif frame.can_id == 0x200 + node:
            controlword, target = struct.unpack('<Hl', frame.data)
            if controlword == ENABLE_OPERATION and previous_controlword != ENABLE_OPERATION:
                assert target == position, (node, target, position)
                enables += 1
            previous_controlword = controlword
    return enables


def quick_stop_seen(frames: List[Frame], node: int, since: int) -> bool:
    """Whether a TPDO1 of ``node`` after frame ``since`` shows QUICK STOP ACTIVE."""
    mask, value = QUICK_STOP_ACTIVE_CODING
    return any(f.can_id == 0x180 + node and int.from_bytes(f.data[:2], 'little') & mask
               == value for f in frames[since:])


@pytest.mark.parametrize('profile', sorted(PROFILES))
def test_master_against_profile(profile: str, channel: str, capture: Capture,
                                config: ServoConfig) -> None:
    """Configure, enable, move, quick stop, fault, reset, enable, disable; frames conform."""
    config = profile_config(config, profile)
    with FakeDriveSet(channel, NODE_IDS, profile=profile) as fakes, \
            DriveSystem(config) as system:
        system.configure()
        assert states(system) == [State.SWITCHED_ON.value] * 3
        system.enable()
        assert states(system) == [State.OPERATION_ENABLED.value] * 3
        assert all(a.statusword & StatusBit.CSP_DRIVE_FOLLOWS_TARGET
                   for a in system.status().axes), 'enabled without bit 12'
        targets = stream_move(system, config, MOVE_BY)
        expected = [axis.scaling.position_to_counts(target)
                    for axis, target in zip(config.axes, targets)]
        assert [abs(fakes[n].position - c) <= TOLERANCE * 1e6 for n, c in
                zip(NODE_IDS, expected)] == [True] * 3
        # Quick stop: every drive leaves OPERATION ENABLED; strict drives show QSA.
        stopped_from = len(capture.frames())
        system.quick_stop()
        assert wait_until(lambda: states(system) == [State.SWITCH_ON_DISABLED.value] * 3,
                          WAIT_S), states(system)
        if PROFILES[profile].quick_stop_min_cycles:
            assert all(quick_stop_seen(capture.frames(), n, stopped_from) for n in NODE_IDS)
        # A drive fault stops every axis and names its cause; reset, enable, move back.
        system.enable()
        fakes.inject_fault(2, FaultKind.EMCY_FAULT)
        assert wait_until(lambda: system.faulted, WAIT_S)
        assert wait_until(lambda: State.OPERATION_ENABLED.value not in states(system), WAIT_S)
        causes = [a.fault_cause for a in system.status().axes]
        assert causes == [FaultCause.STOPPED, FaultCause.DRIVE_FAULT, FaultCause.STOPPED]
        assert any(getattr(f, 'emcy_code', None) == 0x2310 for f in system.faults())
        assert wait_until(lambda: State.QUICK_STOP_ACTIVE.value not in states(system), WAIT_S)
        system.reset_fault()
        assert states(system) == [State.SWITCHED_ON.value] * 3 and not system.faulted
        system.enable()
        stream_move(system, config, tuple(-d for d in MOVE_BY))
        system.disable()
        assert states(system) == [State.SWITCHED_ON.value] * 3
        assert not system.faulted, system.faults()
    frames = capture.frames()
    check_sync_and_rpdo_cycle(frames, config.cycle_time)
    for node in NODE_IDS:
        check_bringup_order(frames, node)
        check_tpdo_cob_ids(frames, node)
        assert check_enable_starts_at_actual(frames, node) == 3
