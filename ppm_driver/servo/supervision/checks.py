"""Supervision checks of the feedback, as pure functions (testable without a bus).

The CAN callbacks of :class:`~ppm_driver.servo.supervision.supervisor.Monitor` build a
:class:`FeedbackSample` from each TPDO and latch what :func:`check_feedback` finds; EMCYs are
sorted by :func:`classify_emcy`: only a drive in FAULT (seen in its statusword) or a code the
configuration lists latches a fault, other emergencies (CAN error passive 0x8120, recovered
from bus-off 0x8140, ...) while the drive stays operational are warnings.
"""

import enum
import math
from dataclasses import dataclass
from typing import Iterable, Optional, Tuple

from ppm_driver.cia402.profile import FAULT_STATES, OperationMode, State, StatusBit
from ppm_driver.servo.config import AxisConfig
from ppm_driver.cia402.emcy import format_emcy
from ppm_driver.servo.scaling import AxisScaling
from ppm_driver.servo.status import FaultCause

#: SYNC cycles a drive may lag in its feedback (transport lag) without a following error.
FEEDBACK_LAG_CYCLES = 1


@dataclass(frozen=True)
class Finding:
    """A fault found by a check: its cause, a kind (reported once per drive), the message."""

    cause: FaultCause
    kind: str
    message: str
    emcy_code: Optional[int] = None


@dataclass(frozen=True)
class FeedbackSample:
    """What one TPDO1 told, with what the master expected.  Positions in counts."""

    state: State
    previous_state: State
    statusword: int
    mode: OperationMode
    expect_enabled: bool
    position: int
    targets: Tuple[int, ...]              # targets this TPDO may answer (see below)
    last_emcy: Optional[Tuple[int, int]] = None   # (code, error register)


def check_feedback(sample: FeedbackSample, axis: AxisConfig, scaling: AxisScaling,
                   cycle_time: float,
                   following_error_count: int) -> Tuple[Optional[Finding], int]:
    """Check one TPDO1; return (what is wrong or None, the new following error count).

    A fault state, a drop out of OPERATION ENABLED while enabled, loss of remote control
    (statusword bit 9) or of "drive follows the target" (bit 12 in mode 8), a following error
    reported by the drive (bit 13) or found by the master (beyond ``following_error_limit``
    for ``following_error_timeout``), and a homing error (bit 13 in mode 6).
    """
    state, statusword = sample.state, sample.statusword
    if state in FAULT_STATES:
        if sample.previous_state in FAULT_STATES:
            return None, 0
        detail = f' ({format_emcy(*sample.last_emcy)})' if sample.last_emcy else ''
        return Finding(FaultCause.DRIVE_FAULT, 'state', f'drive in {state.value}{detail}',
                       sample.last_emcy[0] if sample.last_emcy else None), 0
    if sample.expect_enabled and state is not State.OPERATION_ENABLED:
        return Finding(FaultCause.STATE_LOST, 'state', f'left OPERATION ENABLED (now '
                       f'{state.value}): safe torque off or a drive-internal stop'), 0
    if state is not State.OPERATION_ENABLED:
        return None, 0
    if sample.expect_enabled and not statusword & StatusBit.REMOTE:
        return Finding(FaultCause.STATE_LOST, 'remote', 'switched to local control '
                       '(statusword bit 9 "remote" = 0): the controlword is ignored'), 0
    if sample.mode is OperationMode.HOMING:
        if statusword & StatusBit.HOMING_ERROR:
            return Finding(FaultCause.HOMING_FAILED, 'homing',
                           'homing error (statusword bit 13)'), 0
        return None, 0
    if sample.mode is not OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
        return None, 0
    if statusword & StatusBit.CSP_FOLLOWING_ERROR:
        return Finding(FaultCause.FOLLOWING_ERROR, 'following',
                       'following error reported by the drive (statusword bit 13)'), 0
    if not sample.expect_enabled:
        return None, 0
    if not statusword & StatusBit.CSP_DRIVE_FOLLOWS_TARGET:
        return Finding(FaultCause.STATE_LOST, 'follows', 'stopped following the target '
                       '(statusword bit 12 = 0 in cyclic synchronous position mode)'), 0
    return _check_following_error(sample, axis, scaling, cycle_time, following_error_count)


def _check_following_error(sample: FeedbackSample, axis: AxisConfig, scaling: AxisScaling,
                           cycle_time: float, count: int) -> Tuple[Optional[Finding], int]:
    """Check the following error the master sees, like 0x6065 / 0x6066 in the drive.

    ``sample.targets`` are the target of the SYNC the TPDO answers and those of the
    :data:`FEEDBACK_LAG_CYCLES` SYNCs before it (a drive may answer with the position it had
    before applying the latest target); the smallest error counts.
    """
    error = min((abs(t - sample.position) for t in sample.targets), default=0)
    window = scaling.magnitude_to_counts(axis.following_error_limit)
    if error <= window:
        return None, 0
    count += 1
    needed = max(1, math.ceil(axis.following_error_timeout / cycle_time))
    if count < needed:
        return None, count
    return Finding(FaultCause.FOLLOWING_ERROR, 'following',
                   f'following error {error * scaling.resolution:.6f} m exceeds '
                   f'{axis.following_error_limit:.6f} m'), count


class EmcyClass(enum.Enum):
    """What an emergency message means to the master."""

    RESET = 'reset'          # error code 0x00xx: the drive's errors are gone
    WARNING = 'warning'      # reported and logged; the drive's own state decides the rest
    FAULT = 'fault'          # listed in latched_emcy_codes: latched whatever the state


def classify_emcy(code: int, latched_codes: Iterable[int]) -> EmcyClass:
    """Sort an EMCY error code (CiA 301)."""
    if code & 0xFF00 == 0:
        return EmcyClass.RESET
    if code in tuple(latched_codes):
        return EmcyClass.FAULT
    return EmcyClass.WARNING


def silent_too_long(now: float, last: Optional[float], limit: float) -> bool:
    """Return whether nothing was heard for more than ``limit`` [s] (never heard: False)."""
    return last is not None and limit > 0 and now - last > limit
