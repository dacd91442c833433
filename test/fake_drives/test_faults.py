"""What an injected fault lets through on a fake drive's link."""

import time

from ppm_driver.fake_drives.faults import LinkFaults


def test_healthy_link_sends_and_receives() -> None:
    """No fault: every frame goes out, the drive listens."""
    link = LinkFaults()
    now = time.monotonic()
    assert link.on_bus(now) and link.may_send(0x701, booted=True, now=now)


def test_stopped_heartbeat_blocks_only_heartbeats_once_booted() -> None:
    """HEARTBEAT_STOP: 0x700 + ID stays away after boot-up; the boot-up itself and PDOs go."""
    link = LinkFaults()
    link.heartbeat_stopped = True
    now = time.monotonic()
    assert not link.may_send(0x701, booted=True, now=now)
    assert link.may_send(0x701, booted=False, now=now)
    assert link.may_send(0x181, booted=True, now=now)


def test_silent_and_bus_off_links_send_nothing() -> None:
    """SILENT cuts the link; BUS_ERROR does so until its time is over."""
    now = time.monotonic()
    silent = LinkFaults()
    silent.silent = True
    assert not silent.on_bus(now) and not silent.may_send(0x181, True, now)
    bus_off = LinkFaults()
    bus_off.off_bus_until = now + 1.0
    assert not bus_off.may_send(0x181, True, now)
    assert bus_off.on_bus(now + 1.0) and bus_off.may_send(0x181, True, now + 1.0)
