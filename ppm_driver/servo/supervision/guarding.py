"""Node guarding and life guarding (CiA 301), for drives without a consumer heartbeat 0x1016.

A drive that cannot consume the master's heartbeat is guarded instead: the master sends a
remote request (RTR) on COB-ID 0x700 + node ID every guard time 0x100C; the drive answers with
one byte, bit 7 a toggle that alternates from answer to answer and bits 0..6 its NMT state.
The drive detects the master's loss (life guarding) when no request comes for guard time x life
time factor 0x100D; the master detects the drive's loss when answers stop (the same silence
check as a lost heartbeat) or when the toggle bit does not alternate (an answer was lost).
Heartbeat and node guarding share the COB-ID, so a guarded drive's producer heartbeat 0x1017
is 0.

The master's values: guard time = ``heartbeat_period`` (the drive reports its state as often
as a heartbeat would), life time factor = ``drive_consumer_timeout`` / ``heartbeat_period``
rounded up (the drive stops no earlier than it would by its consumer heartbeat).
"""

import math
from dataclasses import dataclass
from typing import Optional, Tuple

from ppm_driver.servo.errors import ServoConfigError

#: Guard time 0x100C [ms] (UNSIGNED16) and life time factor 0x100D (UNSIGNED8), CiA 301.
OD_GUARD_TIME = 0x100C
OD_LIFE_TIME_FACTOR = 0x100D
#: COB-ID base of the guarding requests and answers (= heartbeat).
COB_NODE_GUARDING = 0x700
#: Toggle bit of a guarding answer; the other bits are the NMT state.
TOGGLE_BIT = 0x80
#: Largest guard time [ms] and life time factor the objects hold.
MAX_GUARD_TIME_MS = 0xFFFF
MAX_LIFE_TIME_FACTOR = 0xFF


def guarding_values(heartbeat_period: float, drive_consumer_timeout: float) -> Tuple[int, int]:
    """Return (guard time 0x100C [ms], life time factor 0x100D); ServoConfigError if unfit.

    :param heartbeat_period: the master's request period [s] (= the guard time).
    :param drive_consumer_timeout: the drive's master-loss time [s]; life time >= this.
    """
    guard_ms = round(heartbeat_period * 1000)
    factor = math.ceil(round(drive_consumer_timeout * 1000) / guard_ms) if guard_ms else 0
    if not 1 <= guard_ms <= MAX_GUARD_TIME_MS or not 1 <= factor <= MAX_LIFE_TIME_FACTOR:
        raise ServoConfigError(
            f'node guarding: heartbeat_period {heartbeat_period:g} s (guard time 0x100C, '
            f'1..{MAX_GUARD_TIME_MS} ms) and drive_consumer_timeout {drive_consumer_timeout:g} '
            f's (life time factor 0x100D = timeout / period, 1..{MAX_LIFE_TIME_FACTOR}) do not '
            f'fit the objects')
    return guard_ms, factor


@dataclass
class NodeGuard:
    """The master's node guarding of one drive (fields guarded by the core's lock).

    :param node_id: the guarded drive's node ID.
    :param guard_time_s: period of the master's requests [s].
    """

    node_id: int
    guard_time_s: float
    active: bool = False          # requests go out (set once the drive's 0x1017 is 0)
    next_request: float = 0.0     # time.monotonic() of the next request [s]
    expected_toggle: Optional[int] = None   # None: the next answer sets the reference
    answers: int = 0

    @property
    def cob_id(self) -> int:
        """COB-ID of the requests and answers."""
        return COB_NODE_GUARDING + self.node_id

    def request_due(self, now: float) -> bool:
        """Return whether a request is due at ``now`` [s, monotonic]; if so, plan the next."""
        if not self.active or now < self.next_request:
            return False
        self.next_request += self.guard_time_s
        if self.next_request <= now:          # late (or the first): the cadence starts anew
            self.next_request = now + self.guard_time_s
        return True

    def take_answer(self, byte: int) -> bool:
        """Take an answer's byte; return False when its toggle bit did not alternate."""
        toggle = 1 if byte & TOGGLE_BIT else 0
        expected, self.expected_toggle = self.expected_toggle, toggle ^ 1
        self.answers += 1
        return expected is None or toggle == expected

    def restart(self) -> None:
        """Forget the toggle (the drive booted: its first answer has toggle 0 again)."""
        self.expected_toggle = None
