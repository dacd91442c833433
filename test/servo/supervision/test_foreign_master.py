"""A second CANopen master on the bus is detected and refused.

Before its SYNC and heartbeat start, configure() listens for a SYNC (COB-ID 0x080) or a
heartbeat of the master's node ID from someone else and refuses with SecondMasterError; while
running, a SYNC it did not send is a latched fault.
"""

import dataclasses
import threading
import time

import can
import pytest

from ppm_driver.fake_drives import FakeDriveSet
from ppm_driver.servo import (DriveSystem, FaultCause, load_servo_config, SecondMasterError,
                              ServoConfig, State)
from support.can_capture import Capture, wait_until
from ..vcan_scenarios import NODE_IDS, TEST_TIME_SCALE

WAIT_S = 3.0 * TEST_TIME_SCALE


def nmt_resets(capture: Capture) -> int:
    """Return how many NMT reset node commands were sent."""
    return sum(1 for f in capture.frames() if f.can_id == 0 and f.data[:1] == b'\x81')


def test_second_drive_system_refuses_to_start(channel: str, capture: Capture,
                                              config: ServoConfig, fakes: FakeDriveSet) -> None:
    """Two DriveSystems on one bus: the second refuses, names the COB-ID, sends nothing."""
    with DriveSystem(config) as first:
        first.configure()
        first.enable()
        with DriveSystem(config) as second:
            with pytest.raises(SecondMasterError, match='COB-ID 0x080') as raised:
                second.configure()
            assert raised.value.cob_id == 0x080
        assert nmt_resets(capture) == 3                 # only the first one's
        assert not first.faulted
        assert [a.state for a in first.status().axes] == [State.OPERATION_ENABLED.value] * 3


def test_foreign_master_heartbeat_is_enough(channel: str, config: ServoConfig,
                                            fakes: FakeDriveSet) -> None:
    """A heartbeat from our master node ID (no SYNC at all): refused, naming 0x77F."""
    listening = dataclasses.replace(config, timeouts=dataclasses.replace(
        config.timeouts, master_listen=0.3))
    stop = threading.Event()
    with can.Bus(interface='virtual', channel=channel) as other:
        def beat() -> None:
            while not stop.wait(0.05):
                other.send(can.Message(arbitration_id=0x77F, data=[5], is_extended_id=False))
        beater = threading.Thread(target=beat, daemon=True)
        beater.start()
        try:
            with DriveSystem(listening) as system:
                with pytest.raises(SecondMasterError, match='0x77F'):
                    system.configure()
        finally:
            stop.set()
            beater.join(1.0)


def test_foreign_sync_while_running_is_a_fault(channel: str, config: ServoConfig,
                                               fakes: FakeDriveSet) -> None:
    """A SYNC we did not send, while running: latched on every axis, all stop."""
    with DriveSystem(config) as system:
        system.configure()
        system.enable()
        with can.Bus(interface='virtual', channel=channel) as other:
            other.send(can.Message(arbitration_id=0x080, data=[], is_extended_id=False))
        assert wait_until(lambda: system.faulted, WAIT_S)
        error = system.faults()[0]
        assert isinstance(error, SecondMasterError) and 'SYNC' in str(error)
        status = system.status()
        assert status.fault_causes == (FaultCause.SECOND_MASTER,)
        assert [a.fault_cause for a in status.axes] == [FaultCause.SECOND_MASTER] * 3
        assert wait_until(lambda: State.OPERATION_ENABLED.value not in
                          [a.state for a in system.status().axes], WAIT_S)


def test_probe_next_to_a_running_master_is_fine(channel: str, config: ServoConfig,
                                                fakes: FakeDriveSet) -> None:
    """probe() (ppm-servo status) never starts a master: it works next to a running one."""
    with DriveSystem(config) as running:
        running.configure()
        with DriveSystem(config) as probing:
            assert [p.reachable for p in probing.probe()] == [True] * 3
        assert not running.faulted


def test_cycle_process_syncs_are_ours_and_another_masters_are_not(channel: str) -> None:
    """ppm_ipc, SYNC from our cycle process: a reconfigure is no alarm; a foreign SYNC is."""
    config = load_servo_config('servo_sim').with_bus(channel=channel)
    with FakeDriveSet(config.channel, NODE_IDS, interface=config.interface), \
            DriveSystem(config) as system:
        system.configure()
        system.enable()
        assert system.status().cycle_process
        for _ in range(3):           # reconfigure while our SYNCs are in flight to us
            system.disable()
            system.configure()
            system.enable()
            time.sleep(0.2)
        assert not system.faulted, system.faults()
        with can.Bus(interface=config.interface, channel=config.channel) as other:
            other.send(can.Message(arbitration_id=0x080, data=[], is_extended_id=False))
            assert wait_until(lambda: system.faulted, WAIT_S)
        assert isinstance(system.faults()[0], SecondMasterError)
