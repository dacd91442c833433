"""Property-based: random targets, preemptions and stops never exceed limits or guards."""

import numpy as np
import pytest
from hypothesis import (
    assume, event, example, given, HealthCheck, settings, strategies as st)

from ppm_driver.kinematics import (
    classify, identify_modes, KinematicsError, load_geometry, Pose, singularity_margins,
    solve_inverse)
from ppm_driver.motion.axes import SimulatedAxes
from ppm_driver.motion.clock import SimulatedClock
from ppm_driver.motion.errors import PlanRejectedError
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.results import ResultCode
from ppm_driver.motion.runner import run_until_idle
from ppm_driver.motion.streamer import TrajectoryStreamer

from .motion_fixtures import (
    assert_setpoints_pass_guards, assert_within_joint_limits, config, joints_of)

GEOMETRY = load_geometry('sorting_cell')
CONFIG = config()
PLANNER = Planner(GEOMETRY, CONFIG)

poses = st.builds(Pose,
                  st.floats(-0.3, 0.3), st.floats(0.35, 0.95), st.floats(-0.45, 0.8))


def _usable(pose: Pose) -> bool:
    """Return True if ``pose`` is in the configured modes and clear of every reject margin."""
    try:
        joints = solve_inverse(GEOMETRY, pose)
        modes = identify_modes(GEOMETRY, joints, pose)
    except KinematicsError:
        return False
    report = classify(singularity_margins(GEOMETRY, joints, pose), GEOMETRY.thresholds)
    return modes == GEOMETRY.modes and report.level != 'reject'


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(first=poses, second=poses, space=st.sampled_from(['joint', 'cartesian']),
       interrupt_after=st.integers(1, 80), stop=st.booleans(),
       scaling=st.sampled_from([1.0, 0.6]))
# Found by this test: a stop of the three sliders next to the B3C3 reach left the checked line.
@example(first=Pose(0.0, 0.5, -0.140625), second=Pose(0.0, 0.5, 0.0), space='joint',
         interrupt_after=12, stop=True, scaling=1.0)
def test_random_motions_keep_limits_and_guards(first, second, space, interrupt_after, stop,
                                               scaling):
    """Whatever is commanded, every executed setpoint is within limits and passes the guards."""
    assume(_usable(first) and _usable(second))
    axes = SimulatedAxes(joints_of(GEOMETRY, 'pick'))
    clock = SimulatedClock()
    streamer = TrajectoryStreamer(PLANNER, axes)
    try:
        streamer.start([first], space, speed_scaling=scaling)
    except PlanRejectedError as rejected:
        assert rejected.reason and rejected.first_violation_time is not None
        assert axes.sent == 0
        event('first plan rejected')
        return
    for _ in range(interrupt_after):
        streamer.step(clock.now())
        clock.advance(CONFIG.cycle_time)
    expected = {ResultCode.SUCCEEDED}
    if stop:
        streamer.stop()
        expected = {ResultCode.CANCELED, ResultCode.SUCCEEDED}
    else:
        try:
            streamer.start([second], space, speed_scaling=scaling)
        except PlanRejectedError as rejected:
            assert rejected.reason
            event('preemption rejected')
    result = run_until_idle(streamer, clock, max_duration=60.0)
    assert result.code in expected, result.message
    event(f'{space}: {result.code.value}')
    history = np.array(axes.history)
    assert_within_joint_limits(history, CONFIG)
    assert_setpoints_pass_guards(GEOMETRY, history)


@pytest.mark.parametrize('name', ['home', 'pick', 'chute_left', 'chute_right'])
def test_named_poses_are_usable_targets(name):
    """The generator of random targets accepts the shipped named poses (sanity of _usable)."""
    assert _usable(GEOMETRY.named_poses[name])
    assert not _usable(Pose(0.0, 0.5, -np.pi / 4))
