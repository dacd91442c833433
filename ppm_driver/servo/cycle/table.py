"""The table the master and its SYNC cycle share: the frames to send, the targets sent.

One fixed layout over a buffer: a ``bytearray`` when the cycle is a thread of the master's
process, a shared memory file (``memfd``) mapped by both when it is a process of its own
(:mod:`.in_process`).  Each side writes its own fields only, so no lock crosses the
processes:

* the master writes the **slots**: per drive the RPDO1 frame sent after every SYNC (COB-ID,
  data, whether to send it), its target [counts] with a *generation* (a new immediate target,
  e.g. hold the actual position, starts a new one), where the target sits in the data, and
  the ``run`` flag;
* the master writes the **queue**: per drive the targets of coming SYNCs (number, generation,
  target), planned ahead so that a master that is late by fewer cycles than it planned ahead
  costs the drives nothing (as Klipper's host queues moves for its MCU);
* the cycle writes the **header** counters (SYNCs sent, cycles skipped) and the **ring** of
  the last :data:`RING_CYCLES` cycles: SYNC number, its time, and the target each drive got
  just before it (the one it applies at that SYNC).

Each cycle (:class:`~ppm_driver.servo.cycle.step.SyncCycle`) the frames to send after SYNC n
are taken *before* SYNC n leaves; the target in them is the queued one for SYNC n + 1 of the
slot's generation, else the slot's new immediate target, else the last one sent (hold).  A slot
is written under a sequence counter (odd while the master writes it; the cycle reads again
until it sees the same even value twice, and keeps the last good frame if the master is
preempted mid-write), the cycle's counters likewise, a queue or ring entry under its SYNC
number (0 while it is rewritten; read before and after the rest).  ``struct.pack_into``
writes a number byte by byte, so the other process can see half of one; these sequences make
a half-written value look rewritten, never valid.  x86 keeps stores (and loads) in order.
"""

import struct
import threading
from typing import Optional, Sequence, Tuple

#: Header: magic, slots, run flag, flags of the cycle, SYNCs sent, cycles skipped, send
#: errors, the time [s, time.monotonic()] the cycle last ran, the counters' sequence (odd
#: while the cycle writes them: ``struct`` writes a number byte by byte, so a reader in the
#: other process could see half of a new count, e.g. 0x100 for 0x1FF -> 0x200).
HEADER = struct.Struct('<4sIII QQQ d I4x')
MAGIC = b'PPMt'
#: Slot: sequence, send flag, COB-ID, DLC, data, target [counts], target generation, byte
#: offset of the 32-bit target in the data (-1: not known, no queued targets).
SLOT = struct.Struct('<IIII8siIi4x')
#: Queue entry: SYNC number (0: being written), generation, target [counts].
QUEUE_ENTRY = struct.Struct('<QIi')
#: Coming SYNCs the queue holds per drive.
QUEUE_CYCLES = 64
#: Ring entry: SYNC number (0: being written), SYNC time [s, time.time()], bit mask of the
#: slots that had a frame sent before it; then one target [counts] per slot.
ENTRY_HEAD = struct.Struct('<QdI4x')
TARGET = struct.Struct('<i')
#: Cycles kept in the ring: the following error check matches a TPDO processed up to this
#: late (0.5 s at 500 Hz: :data:`~ppm_driver.servo.supervision.callbacks.MAX_RECEIVE_LAG_S`).
RING_CYCLES = 256
#: A TPDO stamp older than the ring by up to this much [s] is a late TPDO (not judged); older
#: still, another clock (judged against every target of the ring).
STALE_STAMP_S = 10.0
#: Attempts to read a slot consistently before the last good frame is used.
SLOT_READ_ATTEMPTS = 4
#: Attempts to read the counters consistently before the last good read is used.
COUNTER_READ_ATTEMPTS = 8

_RUN_OFFSET = 8
_FLAGS_OFFSET = 12
_COUNTERS = struct.Struct('<QQQd')
_COUNTERS_OFFSET = 16
_COUNTERS_SEQUENCE_OFFSET = 48
_SEQUENCE = struct.Struct('<I')


def table_size(slots: int) -> int:
    """Return the bytes a table with ``slots`` drives needs."""
    return HEADER.size + slots * (SLOT.size + QUEUE_CYCLES * QUEUE_ENTRY.size) \
        + RING_CYCLES * _entry_size(slots)


def _entry_size(slots: int) -> int:
    return ENTRY_HEAD.size + slots * TARGET.size


class CycleTable:
    """The shared table over ``buffer`` (see the module docstring).

    :param buffer: a writable buffer of :func:`table_size` bytes (``bytearray`` or mmap).
    :param slots: number of drives.
    :param create: write a fresh header (the master); False: check it (the cycle process).
    """

    def __init__(self, buffer, slots: int, create: bool = True) -> None:
        if len(buffer) < table_size(slots):
            raise ValueError(f'cycle table needs {table_size(slots)} bytes, got {len(buffer)}')
        self.buffer = buffer
        self.slots = slots
        self._slots_offset = HEADER.size
        self._queue_offset = HEADER.size + slots * SLOT.size
        self._ring_offset = self._queue_offset + slots * QUEUE_CYCLES * QUEUE_ENTRY.size
        self._entry_size = _entry_size(slots)
        self._targets = struct.Struct(f'<{slots}i')
        self._write_lock = threading.Lock()          # the master's threads, one at a time
        self._good_frames = [None] * slots           # cycle side: last consistent read
        self._good_counters = (0, 0, 0, 0.0)         # master side: last consistent read
        if create:
            buffer[:table_size(slots)] = bytes(table_size(slots))
            HEADER.pack_into(buffer, 0, MAGIC, slots, 0, 0, 0, 0, 0, 0.0, 0)
        else:
            magic, count = HEADER.unpack_from(buffer, 0)[:2]
            if magic != MAGIC or count != slots:
                raise ValueError(f'not a cycle table for {slots} slots')

    # ------------------------------------------------------------------------------------
    # Master side

    def set_running(self, running: bool) -> None:
        """Let the cycle send SYNC and the frames (True) or stay silent (False)."""
        struct.pack_into('<I', self.buffer, _RUN_OFFSET, 1 if running else 0)

    def write_slot(self, slot: int, cob_id: int, data: bytes, target: int, generation: int,
                   target_offset: int, send: bool) -> None:
        """Set the frame sent after every SYNC for ``slot`` (``send`` False: none).

        ``target`` [counts] is the immediate target of ``generation``: the cycle sends it from
        the first cycle that sees the generation, until a queued target of that generation
        replaces it; ``target_offset`` is where the 32-bit target sits in ``data`` (-1: not
        known; queued targets are then not used).
        """
        offset = self._slots_offset + slot * SLOT.size
        with self._write_lock:
            sequence = struct.unpack_from('<I', self.buffer, offset)[0]
            struct.pack_into('<I', self.buffer, offset, (sequence + 1) & 0xFFFFFFFF)
            SLOT.pack_into(self.buffer, offset, (sequence + 1) & 0xFFFFFFFF, int(send),
                           cob_id, len(data), bytes(data), target, generation & 0xFFFFFFFF,
                           target_offset)
            struct.pack_into('<I', self.buffer, offset, (sequence + 2) & 0xFFFFFFFF)

    def queue_target(self, slot: int, number: int, target: int, generation: int) -> None:
        """Queue ``target`` [counts] for SYNC ``number`` (applied at it) in ``generation``."""
        offset = self._queue_offset + (slot * QUEUE_CYCLES + number % QUEUE_CYCLES) \
            * QUEUE_ENTRY.size
        with self._write_lock:
            QUEUE_ENTRY.pack_into(self.buffer, offset, 0, generation & 0xFFFFFFFF, target)
            QUEUE_ENTRY.pack_into(self.buffer, offset, number, generation & 0xFFFFFFFF,
                                  target)

    def flags(self) -> int:
        """Return the flags the cycle published (e.g. that it runs at SCHED_FIFO)."""
        return struct.unpack_from('<I', self.buffer, _FLAGS_OFFSET)[0]

    def counters(self) -> Tuple[int, int, int, float]:
        """Return (SYNCs sent, cycles skipped, send errors, monotonic time of the last cycle).

        Read under the counters' sequence; the last consistent read if the cycle was
        preempted while writing them.
        """
        for _ in range(COUNTER_READ_ATTEMPTS):
            first = _SEQUENCE.unpack_from(self.buffer, _COUNTERS_SEQUENCE_OFFSET)[0]
            if first & 1:
                continue
            counters = _COUNTERS.unpack_from(self.buffer, _COUNTERS_OFFSET)
            if _SEQUENCE.unpack_from(self.buffer, _COUNTERS_SEQUENCE_OFFSET)[0] == first:
                self._good_counters = counters
                return counters
        return self._good_counters

    @property
    def syncs_sent(self) -> int:
        """Number of SYNCs the cycle has sent (or is about to send: counted first)."""
        return self.counters()[0]

    def sync_time(self, number: int) -> Optional[float]:
        """Return the time [s, time.time()] SYNC ``number`` was sent, None if not in the ring."""
        offset = self._ring_offset + (number % RING_CYCLES) * self._entry_size
        seen, sync_time, _ = ENTRY_HEAD.unpack_from(self.buffer, offset)
        if seen != number:
            return None
        # Read again: the cycle zeroes the number before it rewrites the time (byte by byte),
        # so a time read while the entry became another SYNC's would be half of each.
        return sync_time if struct.unpack_from('<Q', self.buffer, offset)[0] == number \
            else None

    def newest_recorded(self) -> int:
        """Return the number of the newest SYNC in the ring, counted or not yet.

        The cycle records a SYNC in the ring before it sends it and publishes its counters
        after, and a read of the counters that meets the cycle writing them returns the last
        consistent one: a frame received in between answers a SYNC above that count.
        """
        newest = self.syncs_sent
        for _ in range(RING_CYCLES):
            if self.sync_time(newest + 1) is None:
                break
            newest += 1
        return newest

    def sync_at(self, timestamp: Optional[float]) -> Optional[int]:
        """Return the number of the last SYNC sent at or before ``timestamp`` (time.time()).

        None when no SYNC of the ring fits (a timestamp of another clock, older than the ring,
        or none).  A binary search: SYNC times grow with their numbers.
        """
        if timestamp is None:
            return None
        newest = self.newest_recorded()
        low, high = max(1, newest - RING_CYCLES + 1), newest
        found = None
        while low <= high:
            middle = (low + high) // 2
            sync_time = self.sync_time(middle)
            if sync_time is None:            # being rewritten: only newer ones are valid
                low = middle + 1
            elif sync_time <= timestamp:
                found, low = middle, middle + 1
            else:
                high = middle - 1
        return found

    def targets_at(self, slot: int, timestamp: Optional[float], lag_cycles: int,
                   after_sync: int = 0) -> Tuple[int, ...]:
        """Return the targets [counts] a TPDO received at ``timestamp`` may answer.

        The target applied at the last SYNC sent at or before ``timestamp`` (time.time()) and
        those of the ``lag_cycles`` SYNCs before it, only from SYNCs numbered above
        ``after_sync``; none for a TPDO answering a SYNC the ring no longer holds (processed
        that late: nothing to judge it by); every such target when the timestamp fits no SYNC
        otherwise (before the first SYNC, another clock, none).
        """
        number = self.sync_at(timestamp)
        if number is not None:
            targets = (self._target(slot, n)
                       for n in range(max(after_sync + 1, number - lag_cycles), number + 1))
            return tuple(t for t in targets if t is not None)
        newest = self.syncs_sent
        oldest = self.sync_time(newest - RING_CYCLES + 1) if newest > RING_CYCLES else None
        if timestamp and oldest is not None and oldest - STALE_STAMP_S < timestamp < oldest:
            return ()                        # answers a SYNC the ring no longer holds
        return tuple(t for _, t in self._entries(slot, after_sync))

    def _target(self, slot: int, number: int) -> Optional[int]:
        """Return the target ``slot`` applied at SYNC ``number``, None if not in the ring."""
        offset = self._ring_offset + (number % RING_CYCLES) * self._entry_size
        seen, _, sent = ENTRY_HEAD.unpack_from(self.buffer, offset)
        if seen != number or not sent & (1 << slot):
            return None
        target = TARGET.unpack_from(self.buffer, offset + ENTRY_HEAD.size + slot * TARGET.size)[0]
        return target if ENTRY_HEAD.unpack_from(self.buffer, offset)[0] == number else None

    def target_change(self, slot: int, since: int, until: int) -> int:
        """Return the target applied at SYNC ``until`` minus that at ``since`` [counts].

        0 when either is no longer (or not yet) in the ring.
        """
        first, last = self._target(slot, since), self._target(slot, until)
        return 0 if first is None or last is None else last - first

    def _entries(self, slot: int, after_sync: int) -> list:
        """Return (SYNC number, target) of the ring's entries for ``slot``, oldest first."""
        mask = 1 << slot
        newest = self.syncs_sent
        found = []
        for number in range(max(after_sync + 1, newest - RING_CYCLES + 1), newest + 1):
            offset = self._ring_offset + (number % RING_CYCLES) * self._entry_size
            seen, _, sent = ENTRY_HEAD.unpack_from(self.buffer, offset)
            if seen != number or not sent & mask:
                continue
            target = TARGET.unpack_from(self.buffer, offset + ENTRY_HEAD.size
                                        + slot * TARGET.size)[0]
            if ENTRY_HEAD.unpack_from(self.buffer, offset)[0] == number:
                found.append((number, target))
        return found

    # ------------------------------------------------------------------------------------
    # Cycle side

    @property
    def running(self) -> bool:
        """Whether the master lets the cycle send."""
        return bool(struct.unpack_from('<I', self.buffer, _RUN_OFFSET)[0])

    def read_slot(self, slot: int) -> Optional[Tuple[int, bytes, int, int, int]]:
        """Return (COB-ID, data, target, generation, target offset) of ``slot``, or None."""
        offset = self._slots_offset + slot * SLOT.size
        for _ in range(SLOT_READ_ATTEMPTS):
            first = struct.unpack_from('<I', self.buffer, offset)[0]
            if first & 1:
                continue
            _, send, cob_id, length, data, target, generation, target_offset = \
                SLOT.unpack_from(self.buffer, offset)
            if struct.unpack_from('<I', self.buffer, offset)[0] == first:
                frame = (cob_id, data[:length], target, generation, target_offset) \
                    if send else None
                self._good_frames[slot] = frame
                return frame
        return self._good_frames[slot]      # the master was preempted mid-write

    def queued_target(self, slot: int, number: int, generation: int) -> Optional[int]:
        """Return the target queued for SYNC ``number`` in ``generation``, or None."""
        offset = self._queue_offset + (slot * QUEUE_CYCLES + number % QUEUE_CYCLES) \
            * QUEUE_ENTRY.size
        seen, entry_generation, target = QUEUE_ENTRY.unpack_from(self.buffer, offset)
        if seen != number or entry_generation != generation & 0xFFFFFFFF:
            return None
        if QUEUE_ENTRY.unpack_from(self.buffer, offset)[:2] != (number, entry_generation):
            return None                      # rewritten while read
        return target

    def record_sync(self, number: int, sync_time: float, targets: Sequence[Optional[int]]
                    ) -> None:
        """Record SYNC ``number`` (before it is sent) with the targets sent before it."""
        offset = self._ring_offset + (number % RING_CYCLES) * self._entry_size
        mask = sum(1 << slot for slot, target in enumerate(targets) if target is not None)
        ENTRY_HEAD.pack_into(self.buffer, offset, 0, sync_time, mask)
        self._targets.pack_into(self.buffer, offset + ENTRY_HEAD.size,
                                *(target or 0 for target in targets))
        ENTRY_HEAD.pack_into(self.buffer, offset, number, sync_time, mask)

    def set_flags(self, flags: int) -> None:
        """Publish the cycle's flags."""
        struct.pack_into('<I', self.buffer, _FLAGS_OFFSET, flags)

    def set_counters(self, syncs: int, skipped: int, errors: int, now: float) -> None:
        """Publish the cycle's counters (under their sequence: see :data:`HEADER`)."""
        # Odd while writing, even after; also right after a cycle killed mid-write.
        writing = _SEQUENCE.unpack_from(self.buffer, _COUNTERS_SEQUENCE_OFFSET)[0] | 1
        _SEQUENCE.pack_into(self.buffer, _COUNTERS_SEQUENCE_OFFSET, writing)
        _COUNTERS.pack_into(self.buffer, _COUNTERS_OFFSET, syncs, skipped, errors, now)
        _SEQUENCE.pack_into(self.buffer, _COUNTERS_SEQUENCE_OFFSET,
                            (writing + 1) & 0xFFFFFFFF)
