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


def fresh(recorder, timeout: float):
    """Return a message ``recorder`` receives after this call, stamped after it too.

    Raises AssertionError saying what was received instead when none comes in ``timeout``.
    """
    since = now()
    recorder.clear()
    message = recorder.wait_for(lambda m: stamped_after(m, since), timeout)
    if message is None:
        received = list(recorder.messages)
        newest = (f'newest stamped {since - stamp_of(received[-1]):.3f} s before the call'
                  if received else 'none')
        raise AssertionError(f'no message stamped after the call within {timeout} s: '
                             f'{len(received)} received ({newest})')
    return message


def now() -> float:
    """Return the system clock [s], the one the driver stamps its messages with."""
    return time.time()
