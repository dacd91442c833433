"""The supervision checks as pure functions: no bus, no threads, every branch."""

import dataclasses

import pytest

from ppm_driver.servo import FaultCause, State
from ppm_driver.cia402.profile import OperationMode, StatusBit
from ppm_driver.servo.supervision.checks import (check_feedback, classify_emcy, EmcyClass,
                                                 FeedbackSample, silent_too_long)
from ..servo_values import fixed_servo_config

AXIS = fixed_servo_config().axes[0]       # window 20 mm, time 50 ms, 1 count/um
SCALING = AXIS.scaling
CYCLE_S = 0.002
ENABLED = 0x0027 | StatusBit.VOLTAGE_ENABLED | StatusBit.REMOTE \
    | StatusBit.CSP_DRIVE_FOLLOWS_TARGET


def sample(**changes: object) -> FeedbackSample:
    """Return a healthy enabled CSP sample with ``changes``."""
    base = FeedbackSample(state=State.OPERATION_ENABLED, previous_state=State.OPERATION_ENABLED,
                          statusword=ENABLED, mode=OperationMode.CYCLIC_SYNCHRONOUS_POSITION,
                          expect_enabled=True, position=1000, targets=(1000,))
    return dataclasses.replace(base, **changes)


def check(value: FeedbackSample, count: int = 0):
    """Run check_feedback on the test axis."""
    return check_feedback(value, AXIS, SCALING, CYCLE_S, count)


def test_healthy_sample_passes() -> None:
    """An enabled drive on its target: nothing found, counter reset."""
    assert check(sample(), count=7) == (None, 0)


@pytest.mark.parametrize('changes, cause, words', [
    ({'state': State.FAULT, 'last_emcy': (0x2310, 0x03)}, FaultCause.DRIVE_FAULT, '0x2310'),
    ({'state': State.SWITCHED_ON}, FaultCause.STATE_LOST, 'left OPERATION ENABLED'),
    ({'statusword': ENABLED & ~StatusBit.REMOTE}, FaultCause.STATE_LOST, 'local control'),
    ({'statusword': ENABLED & ~StatusBit.CSP_DRIVE_FOLLOWS_TARGET}, FaultCause.STATE_LOST,
     'bit 12'),
    ({'statusword': ENABLED | StatusBit.CSP_FOLLOWING_ERROR}, FaultCause.FOLLOWING_ERROR,
     'bit 13'),
    ({'mode': OperationMode.HOMING, 'statusword': ENABLED | StatusBit.HOMING_ERROR},
     FaultCause.HOMING_FAILED, 'homing error'),
])
def test_each_fault_is_found(changes: dict, cause: FaultCause, words: str) -> None:
    """Fault state, dropping out, local control, bit 12 lost, bit 13: found and named."""
    finding, _ = check(sample(**changes))
    assert finding is not None and finding.cause is cause and words in finding.message


def test_fault_state_is_reported_once() -> None:
    """A drive already in FAULT at the previous TPDO is not reported again."""
    assert check(sample(state=State.FAULT, previous_state=State.FAULT))[0] is None


def test_not_enabled_drive_is_not_checked_for_following() -> None:
    """Before enable (e.g. bit 12 still 0 while enabling) nothing is reported."""
    assert check(sample(expect_enabled=False, statusword=ENABLED & ~0x1000))[0] is None
    assert check(sample(expect_enabled=False, state=State.SWITCHED_ON))[0] is None


def test_following_error_needs_the_timeout_and_tolerates_one_cycle_of_lag() -> None:
    """Beyond the window for 25 cycles (50 ms) trips; a lagging TPDO within it does not."""
    window = SCALING.magnitude_to_counts(AXIS.following_error_limit)
    far = sample(position=1000, targets=(1000 + window + 1,))
    count = 0
    for _ in range(24):
        finding, count = check(far, count)
        assert finding is None
    finding, count = check(far, count)
    assert finding is not None and finding.cause is FaultCause.FOLLOWING_ERROR
    lagging = sample(position=1000, targets=(1000, 1000 + window + 1))   # previous target
    assert check(lagging, 24) == (None, 0)


def test_emcy_classes() -> None:
    """Error reset, warnings and the configured codes."""
    assert classify_emcy(0x0000, ()) is EmcyClass.RESET
    assert classify_emcy(0x8120, ()) is EmcyClass.WARNING
    assert classify_emcy(0x2310, ()) is EmcyClass.WARNING        # the statusword decides
    assert classify_emcy(0x8120, (0x8120,)) is EmcyClass.FAULT


def test_silence() -> None:
    """Never heard is not silent; heard too long ago is."""
    assert not silent_too_long(10.0, None, 1.0)
    assert not silent_too_long(10.0, 9.5, 1.0)
    assert silent_too_long(10.0, 8.9, 1.0)
    assert not silent_too_long(10.0, 0.0, 0.0)                    # 0: check off
