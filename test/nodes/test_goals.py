"""MoveTo goals and JointTrajectory messages: what is taken, what is refused and why."""

import math

import pytest
from builtin_interfaces.msg import Duration
from ppm_interfaces.action import MoveTo
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ppm_driver import kinematics
from ppm_driver.motion import MotionSpace
from ppm_driver.nodes import goals
from ppm_driver.nodes.errors import GoalError

MIN_SCALING = 0.05


@pytest.fixture(scope='module')
def geometry():
    """Return the sorting cell."""
    return kinematics.load_geometry('sorting_cell')


def test_a_named_pose_goal_keeps_its_scaling_and_zero_means_the_default(geometry):
    """velocity_scaling 0 is 'the node's speed_scaling' (None), anything else is the goal's."""
    spec = goals.parse_goal(MoveTo.Goal(named_pose='pick'), geometry, MIN_SCALING)
    assert (spec.target, spec.space, spec.speed_scaling) == ('pick', MotionSpace.JOINT, None)
    spec = goals.parse_goal(MoveTo.Goal(named_pose='pick', velocity_scaling=0.3,
                                        space=MoveTo.Goal.SPACE_CARTESIAN),
                            geometry, MIN_SCALING)
    assert (spec.space, spec.speed_scaling) == (MotionSpace.CARTESIAN, 0.3)


def test_pose_and_joint_targets_become_kinematics_types(geometry):
    """target_type selects y, z, beta or the joints."""
    pose = goals.parse_goal(MoveTo.Goal(target_type=MoveTo.Goal.TARGET_POSE, y=0.1, z=0.6,
                                        beta=0.2), geometry, MIN_SCALING)
    assert pose.target == kinematics.Pose(0.1, 0.6, 0.2)
    joints = goals.parse_goal(MoveTo.Goal(target_type=MoveTo.Goal.TARGET_JOINTS,
                                          joints=[-0.16, 0.6, -0.5]), geometry, MIN_SCALING)
    assert joints.target == kinematics.Joints(-0.16, 0.6, -0.5)


@pytest.mark.parametrize('fields, fragment', [
    ({'named_pose': 'pik'}, 'unknown named pose'),
    ({'named_pose': 'pick', 'velocity_scaling': 5.0}, 'velocity_scaling'),
    ({'named_pose': 'pick', 'velocity_scaling': -1.0}, 'velocity_scaling'),
    ({'named_pose': 'pick', 'velocity_scaling': math.nan}, 'velocity_scaling'),
    ({'named_pose': 'pick', 'velocity_scaling': 0.01}, r'\[0.05, 1\]'),
    ({'target_type': 3}, 'target_type'),
    ({'named_pose': 'pick', 'space': 2}, 'space'),
    ({'target_type': MoveTo.Goal.TARGET_POSE, 'y': math.nan}, 'finite'),
    ({'target_type': MoveTo.Goal.TARGET_JOINTS, 'joints': [math.inf, 0.0, 0.0]}, 'finite'),
])
def test_malformed_goals_are_refused_with_the_reason(geometry, fields, fragment):
    """Each malformed goal raises GoalError naming what is wrong."""
    with pytest.raises(GoalError, match=fragment):
        goals.parse_goal(MoveTo.Goal(**fields), geometry, MIN_SCALING)


def test_an_unreachable_but_well_formed_pose_is_left_to_the_planner(geometry):
    """A pose at z = 5 m is unreachable, not malformed: the plan answers INVALID_GOAL."""
    spec = goals.parse_goal(MoveTo.Goal(target_type=MoveTo.Goal.TARGET_POSE, z=5.0), geometry,
                            MIN_SCALING)
    assert spec.target == kinematics.Pose(0.0, 5.0, 0.0)


def _trajectory(names, *points):
    message = JointTrajectory(joint_names=list(names))
    for positions, seconds, extra in points:
        message.points.append(JointTrajectoryPoint(
            positions=list(positions), time_from_start=Duration(
                sec=int(seconds), nanosec=int(round((seconds % 1) * 1e9))), **extra))
    return message


def test_joint_trajectory_becomes_waypoints_in_slider_order():
    """Names in any order; cumulative times become per-segment earliest arrivals."""
    message = _trajectory(['slider_3', 'slider_1', 'slider_2'],
                          ([0.3, 0.1, 0.2], 1.0, {}),
                          ([0.6, 0.4, 0.5], 3.5, {'velocities': [0.0, 0.1, 0.2]}))
    first, second = goals.trajectory_waypoints(message)
    assert first.target == kinematics.Joints(0.1, 0.2, 0.3)
    assert first.time_from_start == pytest.approx(1.0) and first.velocity is None
    assert second.time_from_start == pytest.approx(2.5)
    assert second.velocity == [0.1, 0.2, 0.0]
    assert goals.trajectory_duration(message) == pytest.approx(3.5)


def test_a_first_point_at_time_zero_means_as_soon_as_the_limits_allow():
    """time_from_start 0 of the first point leaves the segment unconstrained."""
    (point,) = goals.trajectory_waypoints(
        _trajectory(['slider_1', 'slider_2', 'slider_3'], ([0.1, 0.2, 0.3], 0.0, {})))
    assert point.time_from_start is None


def test_an_empty_trajectory_means_stop_and_hold():
    """No points: an empty list (the node stops and holds), whatever the names."""
    assert goals.trajectory_waypoints(JointTrajectory()) == []
    assert goals.trajectory_duration(JointTrajectory()) == 0.0


@pytest.mark.parametrize('names, points, fragment', [
    (['slider_1', 'slider_1', 'slider_2'], [([0, 0, 0], 1.0, {})], 'more than once'),
    (['slider_1', 'slider_2'], [([0, 0], 1.0, {})], 'missing slider_3'),
    ([], [([0, 0, 0], 1.0, {})], 'missing slider_1'),
    (['slider_1', 'slider_2', 'elbow'], [([0, 0, 0], 1.0, {})], 'joint_names'),
    (['slider_1', 'slider_2', 'slider_3'], [([0, 0, 0], 1.0, {}), ([0, 0, 0], 1.0, {})],
     'must be later'),
    (['slider_1', 'slider_2', 'slider_3'], [([0, 0, 0], 2.0, {}), ([0, 0, 0], 1.0, {})],
     'must be later'),
    (['slider_1', 'slider_2', 'slider_3'], [([0, 0], 1.0, {})], '3 positions'),
    (['slider_1', 'slider_2', 'slider_3'], [([0, 0, 0], 1.0, {'velocities': [0.0]})],
     '0 or 3 velocities'),
    (['slider_1', 'slider_2', 'slider_3'],
     [([0, 0, 0], 1.0, {'accelerations': [1.0, 0.0, 0.0]})], 'not supported'),
    (['slider_1', 'slider_2', 'slider_3'], [([0, 0, math.nan], 1.0, {})], 'finite'),
])
def test_malformed_joint_trajectories_are_refused(names, points, fragment):
    """As joint_trajectory_controller: each name once, strictly increasing times, sizes."""
    with pytest.raises(GoalError, match=fragment):
        goals.trajectory_waypoints(_trajectory(names, *points))
