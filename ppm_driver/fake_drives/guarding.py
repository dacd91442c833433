"""Node guarding answers and life guarding of a fake drive (CiA 301).

The master sends a remote request (RTR) on COB-ID 0x700 + node ID; a drive whose dictionary has
guard time 0x100C and life time factor 0x100D answers with one byte: bit 7 a toggle (0 in the
first answer after a reset, then alternating) and bits 0..6 its NMT state.  A drive whose
producer heartbeat 0x1017 is not 0 uses the heartbeat protocol and leaves requests unanswered
(CiA 301: heartbeat or node guarding, not both).  Life guarding: once a request has come and
guard time x life time factor is not 0, no request for that long means the master is lost;
the drive then reacts as to a heartbeat consumer timeout.

canopen's listener drops remote frames, so :class:`RemoteRequestListener` hands them to the
drives.
"""

from typing import Mapping, Optional, Protocol

import can
import canopen
from canopen.nmt import NMT_STATES
from canopen.sdo import SdoAbortedError

from ppm_driver import cia402

OD_GUARD_TIME = 0x100C
OD_LIFE_TIME_FACTOR = 0x100D
#: COB-ID base of guarding requests and answers (shared with the heartbeat).
COB_NODE_GUARDING = 0x700
TOGGLE_BIT = 0x80
_STATE_CODES = {name: code for code, name in NMT_STATES.items()}


class GuardedDrive(Protocol):
    """What the listener needs of a drive."""

    def on_guarding_request(self) -> None:
        """Answer a node guarding request for this drive."""


class NodeGuarding:
    """The node guarding of one fake drive (called with the drive's lock held).

    :param node: the drive's canopen LocalNode (its dictionary and stored values).
    """

    def __init__(self, node: canopen.LocalNode) -> None:
        self._node = node
        self._toggle = 0
        self._last_request: Optional[float] = None   # time.monotonic() [s]; None: not armed
        self._life_time_s = 0.0

    def answer(self, now: float) -> Optional[bytes]:
        """Take a request at ``now`` [s, monotonic]; return the answer, None if not guarding."""
        od = self._node.object_dictionary
        if OD_GUARD_TIME not in od or OD_LIFE_TIME_FACTOR not in od \
                or self._value(cia402.OD_PRODUCER_HEARTBEAT_TIME):
            return None
        self._life_time_s = self._value(OD_GUARD_TIME) * self._value(OD_LIFE_TIME_FACTOR) / 1000
        self._last_request = now
        byte = (TOGGLE_BIT if self._toggle else 0) | _STATE_CODES[self._node.nmt.state]
        self._toggle ^= 1
        return bytes([byte])

    def life_time_over(self, now: float) -> bool:
        """Return whether life guarding finds the master lost at ``now`` [s, monotonic]."""
        last = self._last_request
        return last is not None and self._life_time_s > 0 and now - last > self._life_time_s

    def disarm(self) -> None:
        """Master loss handled: life guarding waits for the next request."""
        self._last_request = None

    def reset(self) -> None:
        """NMT reset: the next answer has toggle 0, life guarding waits for a request."""
        self._toggle = 0
        self._last_request = None

    def _value(self, index: int) -> int:
        od = self._node.object_dictionary
        if index not in od:
            return 0
        try:
            return int(od[index].decode_raw(self._node.get_data(index, 0)))
        except SdoAbortedError:
            return 0                      # no value in the file and none written


class RemoteRequestListener(can.Listener):
    """Hands remote requests on 0x701..0x77F to the drive with that node ID.

    :param drives: the drives by node ID.
    """

    def __init__(self, drives: Mapping[int, GuardedDrive]) -> None:
        self._drives = drives

    def on_message_received(self, msg: can.Message) -> None:
        """Pass a guarding request to its drive."""
        if not msg.is_remote_frame or msg.is_extended_id \
                or msg.arbitration_id & ~0x7F != COB_NODE_GUARDING:
            return
        drive = self._drives.get(msg.arbitration_id & 0x7F)
        if drive is not None:
            drive.on_guarding_request()

    def stop(self) -> None:
        """Nothing to release."""
