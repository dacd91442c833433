"""The setpoint checks as pure functions: limits, count, finiteness, jumps."""

import math

import pytest

from ppm_driver.servo import LimitError
from ppm_driver.servo.setpoints import check_setpoints, check_step
from .servo_values import fixed_servo_config

AXES = fixed_servo_config().axes        # +-0.8 m, 0.5 m/s, window 20 mm


@pytest.mark.parametrize('positions, words', [
    ([0.0, 0.0], 'expected 3'), ([0.0, math.nan, 0.0], 'y2'), (['x', 0, 0], 'numbers'),
    ([0.0, 0.0, 0.81], 'y3: setpoint 0.810000 m outside'), (None, 'numbers')])
def test_bad_setpoints(positions: object, words: str) -> None:
    """Each kind of bad setpoint raises LimitError naming it."""
    with pytest.raises(LimitError, match=words):
        check_setpoints(AXES, positions)


def test_good_setpoints_become_floats() -> None:
    """Integers and numpy-like numbers are taken as floats."""
    assert check_setpoints(AXES, [0, 0.5, -0.8]) == [0.0, 0.5, -0.8]


def test_step_check() -> None:
    """The first setpoint after enable must be near the actual one; later ones by speed."""
    axis = AXES[0]
    check_step(axis, 0.002, None, None, 0.5, 0.0)                    # nothing to compare
    check_step(axis, 0.002, 0.0, None, 0.019, 0.0)                  # within the window
    with pytest.raises(LimitError, match='stale or discontinuous'):
        check_step(axis, 0.002, 0.0, None, 0.03, 0.0)
    check_step(axis, 0.002, 0.0, 10.0, 0.002, 10.002)               # 1 m/s for 2 ms: ok
    with pytest.raises(LimitError, match='jumps'):
        check_step(axis, 0.002, 0.0, 10.0, 0.003, 10.002)
    check_step(axis, 0.002, 0.0, 10.0, 0.05, 10.06)                 # long pause: allowed
