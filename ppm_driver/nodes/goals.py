"""MoveTo goals and JointTrajectory messages turned into motion targets, or refused.

Both are checked completely before anything is planned, so a malformed request is refused
with its reason (a MoveTo goal in the action's goal callback: ``ros2 action send_goal`` then
prints "Goal was rejected"). JointTrajectory follows joint_trajectory_controller: every joint
named once, strictly increasing ``time_from_start``, ``header.stamp`` in the future delays the
start, an empty trajectory stops and holds.
"""

import dataclasses
import math
from typing import List, Optional, Sequence, Union

from ppm_interfaces.action import MoveTo
from trajectory_msgs.msg import JointTrajectory

from ppm_driver import kinematics
from ppm_driver.motion import MotionSpace, Waypoint
from ppm_driver.nodes.errors import GoalError

JOINT_NAMES = ('slider_1', 'slider_2', 'slider_3')

SPACES = {MoveTo.Goal.SPACE_JOINT: MotionSpace.JOINT,
          MoveTo.Goal.SPACE_CARTESIAN: MotionSpace.CARTESIAN}

Target = Union[str, 'kinematics.Pose', 'kinematics.Joints']


@dataclasses.dataclass(frozen=True)
class GoalSpec:
    """A checked MoveTo goal: target, space and the goal's own speed scaling (None: default)."""

    target: Target
    space: MotionSpace
    speed_scaling: Optional[float]


def parse_goal(goal: MoveTo.Goal, geometry: 'kinematics.Geometry',
               min_speed_scaling: float) -> GoalSpec:
    """Return the goal's target, space and scaling; GoalError naming what is wrong.

    A pose or joint target must be finite and within the geometry's bounds (a value far outside
    the workspace is malformed, not merely unreachable); whether it is reachable is the plan's
    question.
    """
    if goal.named_pose:
        if goal.named_pose not in geometry.named_poses:
            raise GoalError(f'unknown named pose {goal.named_pose!r} (known: '
                            f'{", ".join(geometry.named_poses)})')
        target: Target = goal.named_pose
    elif goal.target_type == MoveTo.Goal.TARGET_POSE:
        target = kinematic(kinematics.Pose, goal.y, goal.z, goal.beta)
    elif goal.target_type == MoveTo.Goal.TARGET_JOINTS:
        target = kinematic(kinematics.Joints, *goal.joints)
    else:
        raise GoalError(f'target_type must be {MoveTo.Goal.TARGET_POSE} (pose) or '
                        f'{MoveTo.Goal.TARGET_JOINTS} (joints), got {goal.target_type}')
    if goal.space not in SPACES:
        raise GoalError(f'space must be {MoveTo.Goal.SPACE_JOINT} (joint) or '
                        f'{MoveTo.Goal.SPACE_CARTESIAN} (cartesian), got {goal.space}')
    scaling = goal.velocity_scaling
    if not math.isfinite(scaling) or not (scaling == 0.0 or min_speed_scaling <= scaling <= 1.0):
        raise GoalError(f'velocity_scaling must be in [{min_speed_scaling:g}, 1] (0: the '
                        f'speed_scaling parameter), got {scaling}')
    check_bounds(geometry, target)
    return GoalSpec(target, SPACES[goal.space], scaling or None)


def check_bounds(geometry: 'kinematics.Geometry', target: Target) -> None:
    """Refuse a pose or joints far outside the workspace (GoalError)."""
    try:
        if isinstance(target, kinematics.Pose):
            kinematics.solve_inverse(geometry, target)
        elif isinstance(target, kinematics.Joints):
            kinematics.solve_forward(geometry, target)
    except kinematics.InvalidInputError as error:
        raise GoalError(str(error)) from None
    except kinematics.KinematicsError:
        pass   # unreachable: the planner answers INVALID_GOAL with the equation


def kinematic(kind, *values):
    """Return ``kind(*values)`` (Pose or Joints); GoalError for NaN, inf or text."""
    try:
        return kind(*(float(v) for v in values))
    except (kinematics.KinematicsError, TypeError, ValueError) as error:
        raise GoalError(str(error)) from None


def describe(target: Target) -> str:
    """Return a short description of a target for the log."""
    if isinstance(target, str):
        return f'named pose {target!r}'
    return str(target)


def trajectory_waypoints(message: JointTrajectory) -> List[Waypoint]:
    """Convert a JointTrajectory to motion waypoints (joint space); GoalError if malformed.

    As joint_trajectory_controller: the names must be slider_1..3, each once, in any order;
    each point has 3 positions, 0 or 3 velocities, no accelerations or efforts other than 0;
    ``time_from_start`` strictly increases (the first may be 0: as soon as the limits allow).
    Each time is the earliest arrival: a point is reached then, or later where the limits
    need longer. An empty trajectory (no points) gives an empty list: stop and hold.
    """
    if not message.points:
        return []
    names = list(message.joint_names)
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise GoalError(f'joint_names: {", ".join(duplicates)} given more than once')
    unknown = sorted(set(names) - set(JOINT_NAMES))
    missing = [name for name in JOINT_NAMES if name not in names]
    if unknown or missing:
        raise GoalError(f'joint_names must name {", ".join(JOINT_NAMES)} once each, got '
                        f'{names}' + (f' (missing {", ".join(missing)})' if missing else ''))
    order = [names.index(name) for name in JOINT_NAMES]
    waypoints, previous = [], None
    for index, point in enumerate(message.points):
        _check_point(index, point)
        at = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        if previous is not None and not at > previous:
            raise GoalError(f'point {index}: time_from_start {at:g} s must be later than the '
                            f'previous point\'s {previous:g} s')
        joints = kinematic(kinematics.Joints, *(point.positions[i] for i in order))
        velocity = [float(point.velocities[i]) for i in order] if point.velocities else None
        if velocity is not None and not all(math.isfinite(v) for v in velocity):
            raise GoalError(f'point {index}: velocities must be finite, got {velocity}')
        span = at - (previous or 0.0)
        waypoints.append(Waypoint(joints, velocity, span if span > 0.0 else None))
        previous = at
    return waypoints


def _check_point(index: int, point) -> None:
    if len(point.positions) != 3:
        raise GoalError(f'point {index}: needs 3 positions, got {len(point.positions)}')
    for field in ('velocities', 'accelerations', 'effort'):
        values: Sequence[float] = getattr(point, field)
        if values and len(values) != 3:
            raise GoalError(f'point {index}: needs 0 or 3 {field}, got {len(values)}')
    for field in ('accelerations', 'effort'):
        if any(value != 0.0 for value in getattr(point, field)):
            raise GoalError(f'point {index}: {field} are not supported (position and '
                            'velocity only)')


def trajectory_duration(message: JointTrajectory) -> float:
    """Return the last point's time_from_start [s] (0 for an empty trajectory)."""
    if not message.points:
        return 0.0
    last = message.points[-1].time_from_start
    return last.sec + last.nanosec * 1e-9
