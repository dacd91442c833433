"""DriveHub: positions and their setpoint matched by SYNC, motion permission, status."""

import pytest

from ppm_driver.cell.errors import DrivesUnavailableError
from ppm_driver.cell.hub import DriveHub
from ppm_driver.cell.sync_clock import SyncClock
from ppm_driver.motion import SyncAlignedAxes

from .sync_fakes import AnsweringSystem


def test_hub_hands_out_only_positions_that_came_and_their_setpoint():
    """Late TPDOs (5 SYNCs): the hub goes back to the last SYNC all drives answered."""
    system = AnsweringSystem()
    hub = DriveHub()
    clock = SyncClock(hub)
    hub.attach(system)
    hub.set_motion_allowed(True)
    clock.sleep_until(clock.now())
    for cycle in range(2 * SyncClock.LEAD_CYCLES):
        hub.send_setpoints([clock.tag_for(system) * 1e-3] * 3)    # setpoint names its SYNC
        if cycle >= SyncClock.LEAD_CYCLES:
            system.sent += 1                                      # the bus goes on
        clock.sleep_until(clock.now() + system.sync_period)
    tag = clock.tag_for(system)
    on_time = tag - SyncClock.LEAD_CYCLES - 1
    system.answered = (on_time, on_time + 1, on_time)
    assert hub.actual_positions()[0] == pytest.approx(on_time * 1e-3)
    assert hub.answered_setpoint()[0] == pytest.approx((on_time - 1) * 1e-3)
    system.answered = (on_time - 5, on_time - 4, on_time - 5)     # late drives
    assert system.asked[-1] == on_time and hub.actual_positions()[0] == pytest.approx(
        (on_time - 5) * 1e-3)
    assert system.asked[-1] == on_time - 5
    assert hub.answered_setpoint()[0] == pytest.approx((on_time - 6) * 1e-3)
    assert f'positions of SYNC {on_time - 5} ' in hub.describe_feedback()


def test_the_hub_is_sync_aligned_axes():
    """The streamer finds the answered setpoint through the motion layer's declared protocol."""
    assert isinstance(DriveHub(), SyncAlignedAxes)


class StatusSystem(AnsweringSystem):
    """AnsweringSystem with a status that reports ``faults``."""

    def __init__(self, faults: tuple = ()) -> None:
        super().__init__()
        self.faults = faults

    def status(self):
        """Return an object with the faults."""
        return type('Status', (), {'faults': self.faults})()


def test_without_a_system_or_permission_the_hub_refuses_setpoints():
    """No system: unavailable, no status; attached but not active: not enabled or the fault."""
    hub = DriveHub()
    assert hub.status() is None and hub.attached_system() is None
    with pytest.raises(DrivesUnavailableError, match='not configured'):
        hub.actual_positions()
    hub.attach(StatusSystem())
    assert not hub.motion_allowed
    with pytest.raises(DrivesUnavailableError, match='servo_interface is not active'):
        hub.send_setpoints([0.0, 0.0, 0.0])
    hub.attach(StatusSystem(faults=('y2: EMCY 0x2310',)))
    with pytest.raises(DrivesUnavailableError, match='drive fault: y2: EMCY 0x2310'):
        hub.send_setpoints([0.0, 0.0, 0.0])
    hub.set_motion_allowed(True)
    hub.send_setpoints([0.0, 0.0, 0.0])
    assert hub.motion_allowed and hub.status().faults
    hub.detach()
    assert not hub.motion_allowed and hub.status() is None
