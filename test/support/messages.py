"""Helpers for ROS messages received by a test process."""

import time


def stamped_after(message, since: float) -> bool:
    """Whether ``message``'s header stamp [s] is ``since`` or later (no header: True).

    A loaded test process may take in a backlog of messages published long before; their
    stamps tell them apart (the driver stamps with the system clock, as this process reads it).
    """
    stamp = stamp_of(message)
    return stamp is None or stamp >= since


def stamp_of(message):
    """Return ``message``'s header stamp [s] (None without a header)."""
    header = getattr(message, 'header', None)
    return None if header is None else header.stamp.sec + header.stamp.nanosec * 1e-9


def now() -> float:
    """Return the system clock [s], the one the driver stamps its messages with."""
    return time.time()
