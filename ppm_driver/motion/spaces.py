"""Motion spaces and the conversion of targets and kinematic states between them.

Joint space: the slider positions (y1, y2, y3) [m]. Cartesian space: the platform pose
(y [m], z [m], beta [rad]). Positions map through the configured modes: the inverse
kinematics of the geometry's working mode, Eqs. (14)-(17), and the forward kinematics of its
assembly mode, Eqs. (9)-(12). Velocities and accelerations map through the kinematics of
nearby points on the state's Taylor expansion (central differences over ``STATE_STEP``), which
is what the Jacobians of Eq. (18) and their time derivative give, without deriving the latter.
"""

import enum
import math
from typing import Callable, Optional, Sequence, Union

import numpy as np

from ppm_driver.kinematics import (
    AssemblyModeError, Geometry, Joints, KinematicsError, MODE_ROUND_TRIP_TOLERANCE, Pose,
    solve_forward, solve_inverse, solve_inverse_checked)
from ppm_driver.motion.errors import InvalidTargetError
from ppm_driver.motion.generator import MotionState

STATE_STEP = 1e-4  # s, time step of the central differences that map velocities, accelerations

Target = Union[Joints, Pose, str]


class MotionSpace(enum.Enum):
    """Where Ruckig interpolates: on the sliders or on the platform pose."""

    JOINT = 'joint'
    CARTESIAN = 'cartesian'

    @classmethod
    def parse(cls, value: Union['MotionSpace', str]) -> 'MotionSpace':
        """Return the space named ``value`` ('joint' or 'cartesian')."""
        if isinstance(value, cls):
            return value
        try:
            return cls(str(value).lower())
        except ValueError:
            raise InvalidTargetError(
                f"motion space must be 'joint' or 'cartesian', got {value!r}") from None


def joints_of(geometry: Geometry, pose: Sequence[float]) -> np.ndarray:
    """Return the slider positions [m] of ``pose`` in the configured working mode."""
    return solve_inverse(geometry, Pose(*map(float, pose))).as_array()


def pose_of(geometry: Geometry, joints: Sequence[float]) -> np.ndarray:
    """Return the platform pose of ``joints`` in the configured assembly mode."""
    return solve_forward(geometry, Joints(*map(float, joints))).as_array()


def resolve_target(geometry: Geometry, target: Target, space: MotionSpace) -> np.ndarray:
    """Return ``target`` as a position of ``space`` (joints [m] or pose [m, m, rad]).

    Named targets are the geometry's named poses (pick, home, the destinations such as
    chute_left). Every target must be a configuration of both configured modes: a pose goes
    through :func:`~ppm_driver.kinematics.solve_inverse_checked` (the platform ends at that
    pose, not at another assembly branch of the same joints), joints must come back through
    the inverse kinematics of their forward pose. Raises :class:`InvalidTargetError` for an
    unknown name or a target without a solution in the configured modes (its ``__cause__``
    is the kinematics error; an ``AssemblyModeError`` carries ``required_mode``).
    """
    if isinstance(target, str):
        if target not in geometry.named_poses:
            known = ', '.join(sorted(geometry.named_poses)) or 'none'
            raise InvalidTargetError(
                f'unknown named pose {target!r} in geometry {geometry.name!r} (known: {known})')
        target = geometry.named_poses[target]
    if not isinstance(target, (Joints, Pose)):
        raise InvalidTargetError(f'a target is Joints, Pose or a pose name, got {target!r}')
    values = target.as_array()
    if not np.all(np.isfinite(values)):
        raise InvalidTargetError(f'target {target} is not finite')
    try:
        if isinstance(target, Pose):
            joints = solve_inverse_checked(geometry, target).as_array()
            return joints if space is MotionSpace.JOINT else values
        pose = pose_of(geometry, values)
        back = joints_of(geometry, pose)
    except AssemblyModeError as error:
        raise InvalidTargetError(f'target refused: {error}') from error
    except KinematicsError as error:
        raise InvalidTargetError(f'target {target} is outside the workspace: {error}') from error
    if not np.max(np.abs(back - values)) <= MODE_ROUND_TRIP_TOLERANCE:
        raise InvalidTargetError(
            f'target {target} is not in the configured working mode {geometry.working_mode}: '
            f'its pose {Pose(*pose)} has the joints {Joints(*back)} there')
    return values if space is MotionSpace.JOINT else pose


def convert_state(geometry: Geometry, state: MotionState, source: MotionSpace,
                  destination: MotionSpace) -> MotionState:
    """Map a kinematic state between the spaces (identity if they are the same).

    The state is expanded to third order, p(t) = p + v t + a t^2/2 + j t^3/6, mapped at
    t = -h, 0, h and differentiated again: velocity and acceleration are exact to O(h^2).
    The jerk of the result is left at zero (Ruckig's inputs are position, velocity and
    acceleration). Raises a kinematics error if a point has no real solution.
    """
    if source is destination:
        return state
    mapping: Callable[[Geometry, Sequence[float]], np.ndarray] = (
        pose_of if destination is MotionSpace.CARTESIAN else joints_of)
    h = STATE_STEP
    points = [mapping(geometry, _taylor(state, t)) for t in (-h, 0.0, h)]
    if destination is MotionSpace.CARTESIAN:
        points = _unwrap_beta(points)
    before, centre, after = points
    velocity = (after - before) / (2.0 * h)
    acceleration = (after - 2.0 * centre + before) / h ** 2
    if state.is_at_rest(velocity_tolerance=0.0, acceleration_tolerance=0.0) \
            and not np.any(state.jerk):
        velocity, acceleration = np.zeros(3), np.zeros(3)
    return MotionState(centre, velocity, acceleration, np.zeros(3))


def _taylor(state: MotionState, t: float) -> np.ndarray:
    return (state.position + state.velocity * t + state.acceleration * t ** 2 / 2.0
            + state.jerk * t ** 3 / 6.0)


def _unwrap_beta(points):
    reference = points[1][2]
    result = []
    for point in points:
        point = point.copy()
        point[2] = reference + math.remainder(point[2] - reference, 2.0 * math.pi)
        result.append(point)
    return result


def as_position(values: Optional[Sequence[float]], what: str) -> Optional[np.ndarray]:
    """Return ``values`` as a finite (3,) array, None for None; InvalidTargetError otherwise."""
    if values is None:
        return None
    try:
        array = np.asarray(values, dtype=float).reshape(3)
    except (TypeError, ValueError):
        raise InvalidTargetError(f'{what} must be 3 numbers, got {values!r}') from None
    if not np.all(np.isfinite(array)):
        raise InvalidTargetError(f'{what} must be finite, got {values!r}')
    return array
