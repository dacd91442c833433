"""The fake drive's node guarding answers and its life guarding (CiA 301).

A test endpoint plays the master: remote requests on 0x700 + node ID, SDO writes of guard
time 0x100C and life time factor 0x100D, NMT start; the fake is the shipped dictionary plus
those two objects.
"""

import pathlib
from typing import List, Optional

import can
import canopen
import pytest

from ppm_driver import cia402
from ppm_driver.cia402.profile import State
from ppm_driver.config_paths import find_config
from ppm_driver.fake_drives import FakeDriveSet
from support.can_capture import Capture, wait_until
from support.eds_fragments import GUARDING_OBJECTS

NODE_ID = 5
GUARD_COB = 0x700 + NODE_ID
WAIT_S = 5.0


@pytest.fixture
def guarding_eds(tmp_path: pathlib.Path) -> str:
    """Return the shipped fake drive EDS with guard time and life time factor added."""
    shipped = find_config('ppm_fake_drive.eds')
    assert shipped is not None
    path = tmp_path / 'guarding.eds'
    path.write_text(pathlib.Path(shipped).read_text() + GUARDING_OBJECTS)
    return str(path)


def request(bus: can.BusABC, timeout: float = 1.0) -> Optional[int]:
    """Send a guarding request; return the answer's byte (None: no answer)."""
    bus.send(can.Message(arbitration_id=GUARD_COB, is_remote_frame=True, dlc=1,
                         is_extended_id=False))
    deadline = timeout
    while True:
        msg = bus.recv(deadline)
        if msg is None:
            return None
        if msg.arbitration_id == GUARD_COB and not msg.is_remote_frame and len(msg.data) == 1:
            return msg.data[0]


def test_answers_alternate_the_toggle_and_report_the_nmt_state(channel: str,
                                                               guarding_eds: str) -> None:
    """Toggle 0, 1, 0... with the NMT state; none while the producer heartbeat is on."""
    with FakeDriveSet(channel, [NODE_ID], eds=guarding_eds) as fakes:
        assert fakes.wait_booted(WAIT_S)
        with can.Bus(interface='virtual', channel=channel) as bus:
            answers = [request(bus) for _ in range(3)]
            assert answers == [0x7F, 0xFF, 0x7F]        # pre-operational, toggling
            fakes[NODE_ID].node.sdo[cia402.OD_PRODUCER_HEARTBEAT_TIME].raw = 100
            heard = [request(bus, timeout=0.5) for _ in range(3)]
            # Heartbeats (0x7F, bit 7 always 0) only: an answer now would have toggle 1.
            assert heard == [0x7F] * 3


def test_life_guarding_stops_the_drive_when_the_requests_stop(
        channel: str, guarding_eds: str, capture: Capture) -> None:
    """Requests keep an operational drive running; none for guard x factor: EMCY 0x8130."""
    with FakeDriveSet(channel, [NODE_ID], eds=guarding_eds) as fakes:
        fake = fakes[NODE_ID]
        assert fakes.wait_booted(WAIT_S)
        with can.Bus(interface='virtual', channel=channel) as bus, \
                can.Bus(interface='virtual', channel=channel) as sdo_bus:
            network = canopen.Network(sdo_bus)
            network.connect()
            try:
                node = network.add_node(NODE_ID, guarding_eds)
                node.sdo[0x100C].raw = 50          # ms
                node.sdo[0x100D].raw = 3           # life time 150 ms
                node.nmt.state = 'OPERATIONAL'
                assert wait_until(lambda: fake.nmt_state == 'OPERATIONAL', WAIT_S)
                states: List[State] = []
                for _ in range(10):                # a request every ~20 ms: well within
                    assert request(bus) is not None
                    states.append(fake.state)
                assert State.FAULT not in states and State.FAULT_REACTION_ACTIVE not in states
                assert wait_until(lambda: fake.state in (State.FAULT_REACTION_ACTIVE,
                                                         State.FAULT), WAIT_S)
                assert fake.error_code == cia402.EMCY_HEARTBEAT_ERROR
                assert wait_until(lambda: any(
                    f.can_id == 0x80 + NODE_ID and f.data[:2] == b'\x30\x81'
                    for f in capture.frames()), WAIT_S)
            finally:
                network.disconnect()
