"""SentSetpoints: the setpoint in force at a SYNC, bounded in memory and in age."""

from ppm_driver.cell.sent_setpoints import SentSetpoints


def test_sent_setpoints_give_the_setpoint_in_force_at_a_sync():
    """By SYNC: the one queued for it, else the last before it (held); none before the first."""
    sent = SentSetpoints()
    assert sent.for_sync(10) is None
    sent.add(10, [0.1, 0.2, 0.3])
    sent.add(11, [0.2, 0.3, 0.4])
    sent.add(15, [0.6, 0.7, 0.8])              # the clock skipped SYNCs 12..14
    assert sent.for_sync(9) is None
    assert sent.for_sync(11) == (0.2, 0.3, 0.4)
    assert sent.for_sync(13) == (0.2, 0.3, 0.4)   # the drives held 11's setpoint
    assert sent.for_sync(20) == (0.6, 0.7, 0.8)
    assert sent.for_sync(15 + SentSetpoints.MAX_HOLD_SYNCS + 1) is None   # streaming paused
    sent.add(3, [1.0, 1.0, 1.0])               # SYNC numbers restarted: forget the old ones
    assert sent.for_sync(11) == (1.0, 1.0, 1.0) and sent.for_sync(2) is None
    last = 100 + 3 * SentSetpoints.KEPT - 1
    for sync in range(100, last + 1):
        sent.add(sync, [sync, 0.0, 0.0])
    assert sent.for_sync(last)[0] == last
    assert sent.for_sync(100) is None          # bounded: the oldest are gone
    sent.clear()
    assert sent.for_sync(last) is None
