"""Path and goal tolerances as pure functions: which slider, how far, reached or timed out."""

import numpy as np
import pytest

from ppm_driver.motion.tolerances import (
    delayed_setpoint, goal_error, path_tolerance_violation, Settling, settling,
    within_goal_tolerance)


def test_within_the_path_tolerance_nothing_is_reported():
    """Errors at or below their tolerance are no violation."""
    assert path_tolerance_violation(np.array([0.001, 0.002, 0.003]), np.zeros(3),
                                    (0.001, 0.002, 0.003)) is None


def test_the_slider_furthest_beyond_its_tolerance_is_named():
    """Of two sliders beyond their tolerance the one with the larger error is reported."""
    violation = path_tolerance_violation(np.array([1.0, 1.004, 0.97]), np.ones(3),
                                         (0.001, 0.001, 0.05))
    assert violation.axis == 1
    assert violation.error == pytest.approx(0.004) and violation.tolerance == 0.001
    assert violation.describe() == ('path tolerance: y2 is 0.004000 m from its setpoint '
                                    '(tolerance 0.001000 m)')


def test_a_zero_path_tolerance_is_not_checked():
    """A slider with tolerance 0 never trips, however far off it is."""
    assert path_tolerance_violation(np.array([0.5, 0.0, 0.0]), np.zeros(3),
                                    (0.0, 0.001, 0.001)) is None
    assert path_tolerance_violation(np.array([0.5, 0.0, 0.002]), np.zeros(3),
                                    (0.0, 0.001, 0.001)).axis == 2


def test_the_delayed_setpoint_counts_sends_back():
    """A delay of 1 is the last setpoint; one beyond the history gives the oldest kept."""
    history = [np.full(3, float(n)) for n in range(4)]
    assert delayed_setpoint(history, 1)[0] == 3.0
    assert delayed_setpoint(history, 3)[0] == 1.0
    assert delayed_setpoint(history, 10)[0] == 0.0


def test_goal_tolerance_zero_means_not_checked():
    """Every slider within its goal tolerance, or with tolerance 0, is within."""
    error = goal_error(np.array([1.0, 2.0, 3.0]), np.array([1.0001, 2.5, 3.0]))
    assert np.allclose(error, (1e-4, 0.5, 0.0))
    assert within_goal_tolerance(error, (2e-4, 0.0, 1e-4))
    assert not within_goal_tolerance(error, (2e-4, 0.1, 1e-4))
    assert not within_goal_tolerance(error, (5e-5, 0.0, 1e-4))


def test_settling_reaches_waits_and_times_out():
    """Within the tolerance: reached; outside: settling until goal_time, then timed out."""
    near, far = np.array([1e-5] * 3), np.array([1e-3] * 3)
    tolerance = (1e-4,) * 3
    assert settling(near, tolerance, 0.05, 10.0) is Settling.REACHED
    assert settling(far, tolerance, 0.05, 0.04) is Settling.SETTLING
    assert settling(far, tolerance, 0.05, 0.05) is Settling.SETTLING
    assert settling(far, tolerance, 0.05, 0.06) is Settling.TIMED_OUT
    assert settling(far, tolerance, 0.0, 1e6) is Settling.SETTLING     # no goal time limit
