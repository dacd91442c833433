"""Ruckig wrapper: time-synchronised, jerk-limited, cycle-exact, errors by name."""

import numpy as np
import pytest

from ppm_driver.motion.config import Limits
from ppm_driver.motion.errors import RuckigError
from ppm_driver.motion.generator import JerkLimitedGenerator, MotionState, sample

LIMITS = Limits((1.0, 0.5, 2.0), (5.0, 4.0, 8.0), (50.0, 40.0, 80.0))
CYCLE = 0.002


def _run(generator):
    states = []
    finished = False
    while not finished:
        state, finished = generator.update()
        states.append(state)
        assert len(states) < 100000
    return states


@pytest.mark.parametrize('cycle', [0.004, 0.002, 0.001, 1.0 / 300.0])
def test_update_stream_equals_offline_samples_and_ends_on_the_target(cycle):
    """Cycle-by-cycle update() equals the offline samples and ends on the target."""
    rng = np.random.default_rng(7)
    generator = JerkLimitedGenerator(cycle)
    for _ in range(20):
        start = MotionState.at_rest(rng.uniform(-0.5, 0.5, 3))
        target = rng.uniform(-0.5, 0.5, 3)
        generator.set_position_target(start, target, LIMITS)
        trajectory = generator.calculate()
        times, positions, velocities, _ = sample(trajectory, cycle)
        states = _run(generator)
        assert len(states) == len(times)
        assert np.allclose([s.position for s in states], positions, atol=1e-9)
        assert np.allclose([s.velocity for s in states], velocities, atol=1e-7)
        assert np.allclose(states[-1].position, target, atol=1e-12)
        assert len(times) * cycle == pytest.approx(trajectory.duration, abs=1e-9)


def test_axes_are_time_synchronised_and_within_limits():
    """All moving axes arrive together, within every limit."""
    generator = JerkLimitedGenerator(CYCLE)
    generator.set_position_target(MotionState.at_rest([0, 0, 0]), [0.8, -0.1, 0.05], LIMITS)
    states = _run(generator)
    velocity = np.array([s.velocity for s in states])
    acceleration = np.array([s.acceleration for s in states])
    jerk = np.array([s.jerk for s in states])
    assert np.all(np.abs(velocity) <= np.array(LIMITS.max_velocity) + 1e-9)
    assert np.all(np.abs(acceleration) <= np.array(LIMITS.max_acceleration) + 1e-9)
    assert np.all(np.abs(jerk) <= np.array(LIMITS.max_jerk) + 1e-9)
    moving = np.abs(velocity) > 1e-9
    # Synchronised: every axis that moves is still moving in the second last cycle.
    assert moving[-2].all()


def test_stop_from_motion_reaches_rest_within_limits():
    """The velocity-interface stop reaches rest within the limits."""
    generator = JerkLimitedGenerator(CYCLE)
    start = MotionState(np.zeros(3), np.array([0.9, -0.4, 1.5]), np.array([3.0, 0.0, -6.0]),
                        np.zeros(3))
    generator.set_stop(start, LIMITS)
    states = _run(generator)
    assert states[-1].is_at_rest()
    acceleration = np.array([s.acceleration for s in states])
    assert np.all(np.abs(acceleration) <= np.array(LIMITS.max_acceleration) + 1e-9)


def test_invalid_input_is_reported_by_result_name():
    """Input Ruckig refuses raises RuckigError named ErrorInvalidInput."""
    generator = JerkLimitedGenerator(CYCLE)
    generator.set_position_target(MotionState.at_rest([0, 0, 0]), [0.1, 0.1, 0.1], LIMITS,
                                  target_velocity=[5.0, 0.0, 0.0])
    with pytest.raises(RuckigError) as caught:
        generator.calculate()
    assert caught.value.result_name == 'ErrorInvalidInput'
    with pytest.raises(RuckigError, match='ErrorInvalidInput'):
        generator.update()


def test_minimum_duration_stretches_the_move():
    """minimum_duration stretches a short move to that duration."""
    generator = JerkLimitedGenerator(CYCLE)
    generator.set_position_target(MotionState.at_rest([0, 0, 0]), [0.01, 0, 0], LIMITS,
                                  minimum_duration=1.0)
    assert generator.calculate().duration == pytest.approx(1.0, abs=CYCLE)
