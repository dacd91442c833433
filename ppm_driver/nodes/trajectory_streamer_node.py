"""Node ``trajectory_streamer``: action ``move_to`` and topic ``joint_trajectory``.

A thin adapter over ppm_driver.motion.

Every goal is planned and checked by the motion layer before anything moves; a rejected plan
aborts the goal (``REJECTED`` or ``INVALID_GOAL``, with the reason) and the axes stay where they
are. The motion layer's TrajectoryStreamer runs in its own thread at ``rates.stream_hz``
(StreamerRunner); this node only turns goals into targets and results into action results:

* a new goal (or a joint_trajectory message) while one moves preempts it: the motion layer
  replans from the current position, velocity and acceleration; the old goal ends PREEMPTED;
* cancel decelerates to rest (jerk-limited) and the goal ends canceled;
* a drive fault aborts at once (the servo layer has already quick-stopped every drive): the goal
  ends DRIVE_FAULT; a guard trip stops jerk-limited and ends TRIPPED.

Feedback (progress, time remaining, current pose = direct kinematics of the actual joints)
is published at ``rates.feedback_hz``.
"""

import dataclasses
import math
import threading
from typing import Dict, List, Optional, Set, Tuple

from ppm_interfaces.action import MoveTo
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from ppm_driver import kinematics, motion, servo
from ppm_driver.motion import (MonotonicClock, MotionResult, MotionSpace, Planner, ResultCode,
                               StreamerRunner, TrajectoryStreamer, Waypoint)
from ppm_driver.motion.config import MAX_CONTROL_RATE_HZ
from ppm_driver.nodes._drives import DriveHub, SyncClock, TopicDrives
from ppm_driver.nodes._params import (GEOMETRY, NODE_OPTIONS, ParamSpec, STATE_RATE,
                                      declare_parameters)
from ppm_driver.nodes._runner import run_nodes
from ppm_driver.nodes.errors import (DrivesUnavailableError, GoalError, NodeError,
                                     ParameterError)

NODE_NAME = 'trajectory_streamer'
JOINT_NAMES = ('slider_1', 'slider_2', 'slider_3')
#: Longest wait for a goal's end after the streamer was told to stop [s] (stop + settle).
RESULT_GRACE = 10.0

RESULT_CODES = {
    ResultCode.SUCCEEDED: MoveTo.Result.SUCCESSFUL,
    ResultCode.CANCELED: MoveTo.Result.CANCELED,
    ResultCode.PREEMPTED: MoveTo.Result.PREEMPTED,
    ResultCode.ABORTED: MoveTo.Result.DRIVE_FAULT,       # only the fault listener aborts
    ResultCode.AXIS_FAULT: MoveTo.Result.DRIVE_FAULT,
    ResultCode.GUARD_TRIPPED: MoveTo.Result.TRIPPED,
    ResultCode.PATH_TOLERANCE_VIOLATED: MoveTo.Result.TRIPPED,
    ResultCode.GOAL_TOLERANCE_VIOLATED: MoveTo.Result.TRIPPED,
    ResultCode.RUCKIG_ERROR: MoveTo.Result.TRIPPED,
}

BASE_PARAMETERS = (
    GEOMETRY,
    STATE_RATE,
    ParamSpec('motion_config', 'motion',
              'Motion configuration: a shipped name (config/<name>.yaml) or a path; task '
              'limits, tolerances and singularity policy, and the defaults of the limits '
              'below.'),
    ParamSpec('rates.feedback_hz', 20.0, 'Rate [Hz] of move_to feedback.',
              value_range=(0.5, 200.0)),
    ParamSpec('preemption_lookahead', 0.12,
              'Time [s] ahead of the running plan at which a preempting goal takes over; it is '
              'planned meanwhile, so setpoints keep flowing (0: plan holding the cycle, which '
              'stalls the setpoints for the planning time).', value_range=(0.0, 1.0)),
)


def motion_parameters(config: 'motion.MotionConfig') -> Tuple[ParamSpec, ...]:
    """Return the parameters whose defaults come from the motion config."""
    limits = config.joint_limits
    return (
        ParamSpec('rates.stream_hz', float(config.control_rate),
                  'Rate [Hz] of the setpoints streamed to the drives.',
                  value_range=(10.0, MAX_CONTROL_RATE_HZ)),
        ParamSpec('limits.max_velocity', [float(v) for v in limits.max_velocity],
                  'Slider velocity limits y1, y2, y3 [m/s] (at most the drives\' own).',
                  value_range=(1e-6, 100.0), length=3),
        ParamSpec('limits.max_acceleration', [float(v) for v in limits.max_acceleration],
                  'Slider acceleration limits y1, y2, y3 [m/s^2].',
                  value_range=(1e-6, 1e4), length=3),
        ParamSpec('limits.max_jerk', [float(v) for v in limits.max_jerk],
                  'Slider jerk limits y1, y2, y3 [m/s^3].', value_range=(1e-6, 1e6),
                  length=3),
        ParamSpec('tolerances.path', [float(v) for v in config.tolerances.path],
                  'Path tolerance per slider [m]: largest |actual - commanded| in motion before '
                  'a jerk-limited stop (0: not checked).', value_range=(0.0, 1.0), length=3),
        ParamSpec('tolerances.goal', [float(v) for v in config.tolerances.goal],
                  'Goal tolerance per slider [m] to count a goal as reached (0: not checked).',
                  value_range=(0.0, 1.0), length=3),
        ParamSpec('tolerances.goal_time', float(config.tolerances.goal_time),
                  'Time [s] after the trajectory end to meet the goal tolerance (0: no limit).',
                  value_range=(0.0, 60.0)),
        ParamSpec('speed_scaling', float(config.speed_scaling),
                  'Default velocity scaling in (0, 1] of goals that give 0 (time scaling: '
                  'v*s, a*s^2, j*s^3).', value_range=(1e-3, 1.0)),
    )


def named_pose_parameters(geometry: 'kinematics.Geometry') -> Tuple[ParamSpec, ...]:
    """Return one ``named_poses.<name>`` parameter per named pose of the geometry."""
    return tuple(
        ParamSpec(f'named_poses.{name}', [float(pose.y), float(pose.z), float(pose.beta)],
                  f'Named pose {name!r}: y [m], z [m], beta [rad]; default from the geometry '
                  'file.', length=3)
        for name, pose in geometry.named_poses.items())


class TrajectoryStreamerNode(Node):
    """MoveTo action server and JointTrajectory subscriber streaming to the drives.

    :param drives: DriveHub shared in-process (bringup); None: TopicDrives over
        ``servo/drive_states`` and ``servo/setpoints`` to a servo_interface in another process.
    """

    def __init__(self, drives: Optional[DriveHub] = None, **kwargs) -> None:
        super().__init__(NODE_NAME, **NODE_OPTIONS, **kwargs)
        values = declare_parameters(self, BASE_PARAMETERS)
        config = motion.load_motion_config(values['motion_config'])
        geometry = kinematics.load_geometry(values['geometry'])
        values.update(declare_parameters(self, motion_parameters(config)))
        values.update(declare_parameters(self, named_pose_parameters(geometry)))
        self.geometry = _with_named_poses(geometry, values)
        self.config = dataclasses.replace(
            config.with_control_rate(values['rates.stream_hz']),
            speed_scaling=values['speed_scaling'],
            tolerances=motion.Tolerances(values['tolerances.path'], values['tolerances.goal'],
                                         values['tolerances.goal_time']),
            joint_limits=motion.Limits(values['limits.max_velocity'],
                                       values['limits.max_acceleration'],
                                       values['limits.max_jerk']))
        self.drives = drives if drives is not None else TopicDrives(
            self, values['rates.state_hz'])
        self._feedback_period = 1.0 / values['rates.feedback_hz']
        self._results: Dict[int, MotionResult] = {}
        self._topic_goals: Set[int] = set()
        self._results_changed = threading.Condition()
        self._command_lock = threading.Lock()
        lookahead_cycles = math.ceil(values['preemption_lookahead'] * values['rates.stream_hz'])
        self.streamer = TrajectoryStreamer(Planner(self.geometry, self.config), self.drives,
                                           on_result=self._on_result,
                                           lookahead_cycles=lookahead_cycles)
        self.drives.add_fault_listener(self._on_fault)
        clock = SyncClock(drives) if isinstance(drives, DriveHub) else MonotonicClock()
        self.runner = StreamerRunner(self.streamer, clock).start()
        group = ReentrantCallbackGroup()
        self._action_server = ActionServer(
            self, MoveTo, 'move_to', execute_callback=self._execute,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal: CancelResponse.ACCEPT, callback_group=group)
        self.create_subscription(JointTrajectory, 'joint_trajectory', self._on_trajectory, 10,
                                 callback_group=group)
        self.get_logger().info(
            f'geometry {self.geometry.name!r}, streaming at {self.config.control_rate:g} Hz; '
            f'named poses: {", ".join(self.geometry.named_poses)}')

    # ------------------------------------------------------------------ streamer events
    def _on_result(self, result: MotionResult) -> None:
        with self._results_changed:
            self._results[result.goal_id] = result
            self._results_changed.notify_all()
            topic_goal = result.goal_id in self._topic_goals
        if topic_goal:
            self._log_topic_result(result.goal_id)

    def _log_topic_result(self, goal_id: int) -> None:
        with self._results_changed:
            result = self._results.pop(goal_id, None)
            self._topic_goals.discard(goal_id)
        if result is None:
            return
        if result.succeeded:
            self.get_logger().info(f'joint_trajectory goal {goal_id} done')
        else:
            self.get_logger().warning(f'joint_trajectory goal {goal_id} ended: '
                                      f'{result.code.value}: {result.message}')

    def _on_fault(self, error: Exception) -> None:
        self.streamer.abort(f'drive fault: {error}')

    # ------------------------------------------------------------------ goals
    def parse_goal(self, goal: MoveTo.Goal):
        """Return (target, space, speed scaling or None) of a goal; GoalError if malformed."""
        if goal.named_pose:
            if goal.named_pose not in self.geometry.named_poses:
                raise GoalError(f'unknown named pose {goal.named_pose!r} (known: '
                                f'{", ".join(self.geometry.named_poses)})')
            target = goal.named_pose
        elif goal.target_type == MoveTo.Goal.TARGET_POSE:
            target = _kinematic(kinematics.Pose, goal.y, goal.z, goal.beta)
        elif goal.target_type == MoveTo.Goal.TARGET_JOINTS:
            target = _kinematic(kinematics.Joints, *goal.joints)
        else:
            raise GoalError(f'target_type must be {MoveTo.Goal.TARGET_POSE} (pose) or '
                            f'{MoveTo.Goal.TARGET_JOINTS} (joints), got {goal.target_type}')
        spaces = {MoveTo.Goal.SPACE_JOINT: MotionSpace.JOINT,
                  MoveTo.Goal.SPACE_CARTESIAN: MotionSpace.CARTESIAN}
        if goal.space not in spaces:
            raise GoalError(f'space must be {MoveTo.Goal.SPACE_JOINT} (joint) or '
                            f'{MoveTo.Goal.SPACE_CARTESIAN} (cartesian), got {goal.space}')
        scaling = goal.velocity_scaling
        if not math.isfinite(scaling) or not 0.0 <= scaling <= 1.0:
            raise GoalError(f'velocity_scaling must be in (0, 1] (0: default), got {scaling}')
        return target, spaces[goal.space], (scaling or None)

    def not_ready_reason(self) -> Optional[str]:
        """Return why the drives cannot move now, or None when they can."""
        snapshot = self.drives.drive_states()
        if snapshot is None:
            return 'drives not available: servo_interface not configured'
        if snapshot.faults:
            return f'drive fault latched ({snapshot.faults[0]}): call reset_fault, then enable'
        if not snapshot.enabled:
            return 'drives not enabled: call enable (or activate servo_interface)'
        return None

    def start_motion(self, waypoints: List, space: MotionSpace,
                     scaling: Optional[float]) -> Tuple[Optional[int], int, str]:
        """Plan and start a motion; return (goal id or None, MoveTo error code, reason)."""
        reason = self.not_ready_reason()
        if reason is not None:
            return None, MoveTo.Result.NOT_READY, reason
        try:
            with self._command_lock:
                return self.streamer.start(waypoints, space, scaling), 0, ''
        except motion.PlanRejectedError as error:
            return None, MoveTo.Result.REJECTED, str(error)
        except (motion.InvalidTargetError, kinematics.KinematicsError) as error:
            return None, MoveTo.Result.INVALID_GOAL, str(error)
        except motion.RuckigError as error:
            return None, MoveTo.Result.REJECTED, str(error)
        except DrivesUnavailableError as error:
            return None, MoveTo.Result.NOT_READY, str(error)

    def _execute(self, goal_handle) -> MoveTo.Result:
        try:
            target, space, scaling = self.parse_goal(goal_handle.request)
        except GoalError as error:
            return self._refuse(goal_handle, MoveTo.Result.INVALID_GOAL, str(error))
        goal_id, code, reason = self.start_motion([target], space, scaling)
        if goal_id is None:
            return self._refuse(goal_handle, code, reason)
        self.get_logger().info(f'move_to {_describe(target)} ({space.value}): goal {goal_id}')
        result = self._follow(goal_handle, goal_id)
        return self._finish(goal_handle, result)

    def _follow(self, goal_handle, goal_id: int) -> MotionResult:
        """Publish feedback until the streamer ends goal ``goal_id``; stop it on cancel."""
        stop_sent = False
        while True:
            with self._results_changed:
                self._results_changed.wait_for(lambda: goal_id in self._results,
                                               self._feedback_period)
                if goal_id in self._results:
                    return self._results.pop(goal_id)
            if goal_handle.is_cancel_requested and not stop_sent:
                with self._command_lock:
                    if self.streamer.active_goal_id == goal_id:
                        self.streamer.stop()
                stop_sent = True
            feedback = self.streamer.feedback
            if feedback is not None and feedback.goal_id == goal_id:
                goal_handle.publish_feedback(self._feedback_message(feedback))

    def _feedback_message(self, feedback) -> MoveTo.Feedback:
        message = MoveTo.Feedback(progress=float(feedback.progress),
                                  time_remaining=float(feedback.time_remaining),
                                  joints=list(feedback.actual_joints))
        try:
            pose = kinematics.solve_forward(self.geometry,
                                            kinematics.Joints(*feedback.actual_joints))
            message.y, message.z, message.beta = float(pose.y), float(pose.z), float(pose.beta)
        except kinematics.KinematicsError:
            pose = feedback.desired_pose or (math.nan,) * 3
            message.y, message.z, message.beta = pose
        return message

    def _finish(self, goal_handle, result: MotionResult) -> MoveTo.Result:
        code = RESULT_CODES.get(result.code, MoveTo.Result.TRIPPED)
        response = MoveTo.Result(error_code=code, duration=float(result.time_from_start),
                                 final_joints=list(result.joints))
        if code == MoveTo.Result.SUCCESSFUL:
            goal_handle.succeed()
            self.get_logger().info(f'goal {result.goal_id} succeeded in '
                                   f'{result.time_from_start:.3f} s')
            return response
        response.error_string = f'{result.code.value}: {result.message}'
        if code == MoveTo.Result.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        self.get_logger().warning(f'goal {result.goal_id} ended: {response.error_string}')
        return response

    def _refuse(self, goal_handle, code: int, reason: str) -> MoveTo.Result:
        goal_handle.abort()
        self.get_logger().warning(f'move_to refused (nothing moved): {reason}')
        return MoveTo.Result(error_code=code, error_string=reason,
                             final_joints=list(self._actual_or_nan()))

    def _actual_or_nan(self):
        try:
            return self.drives.actual_positions()
        except (NodeError, servo.ServoError):
            return (math.nan,) * 3

    # ------------------------------------------------------------------ joint_trajectory
    def _on_trajectory(self, message: JointTrajectory) -> None:
        try:
            waypoints = trajectory_waypoints(message)
        except GoalError as error:
            self.get_logger().error(f'joint_trajectory refused: {error}')
            return
        goal_id, _, reason = self.start_motion(waypoints, MotionSpace.JOINT, None)
        if goal_id is None:
            self.get_logger().error(f'joint_trajectory refused (nothing moved): {reason}')
            return
        self.get_logger().info(f'joint_trajectory with {len(waypoints)} points: goal {goal_id}')
        with self._results_changed:
            self._topic_goals.add(goal_id)
            finished = goal_id in self._results
        if finished:
            self._log_topic_result(goal_id)

    def destroy_node(self) -> None:
        """Stop the streaming thread, then destroy the node."""
        self.streamer.abort('node shutting down')
        self.runner.shutdown()
        self._action_server.destroy()
        super().destroy_node()


def trajectory_waypoints(message: JointTrajectory) -> List[Waypoint]:
    """Convert a JointTrajectory (slider_1..3, any order) to motion waypoints; GoalError."""
    names = list(message.joint_names) or list(JOINT_NAMES)
    if sorted(names) != sorted(JOINT_NAMES):
        raise GoalError(f'joint_names must be {", ".join(JOINT_NAMES)}, got {names}')
    if not message.points:
        raise GoalError('a trajectory needs at least one point')
    order = [names.index(name) for name in JOINT_NAMES]
    waypoints, previous = [], 0.0
    for index, point in enumerate(message.points):
        if len(point.positions) != 3:
            raise GoalError(f'point {index}: needs 3 positions, got {len(point.positions)}')
        if point.velocities and len(point.velocities) != 3:
            raise GoalError(f'point {index}: needs 0 or 3 velocities')
        at = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        if at < previous:
            raise GoalError(f'point {index}: time_from_start goes back ({at} s < {previous} s)')
        joints = _kinematic(kinematics.Joints, *(point.positions[i] for i in order))
        velocity = [float(point.velocities[i]) for i in order] if point.velocities else None
        waypoints.append(Waypoint(joints, velocity, (at - previous) or None))
        previous = at
    return waypoints


def _kinematic(kind, *values):
    try:
        return kind(*(float(v) for v in values))
    except kinematics.KinematicsError as error:
        raise GoalError(str(error)) from None


def _describe(target) -> str:
    if isinstance(target, str):
        return f'named pose {target!r}'
    return str(target)


def _with_named_poses(geometry: 'kinematics.Geometry', values: dict) -> 'kinematics.Geometry':
    """Return the geometry with the ``named_poses.*`` parameters (validated by the geometry)."""
    poses = {name: kinematics.Pose(*values[f'named_poses.{name}'])
             for name in geometry.named_poses}
    if poses == dict(geometry.named_poses):
        return geometry
    try:
        return dataclasses.replace(geometry, named_poses=poses)
    except kinematics.GeometryError as error:
        raise ParameterError(f'parameter {error}') from error


def main(args: Optional[List[str]] = None) -> int:
    """Run trajectory_streamer on its own (drives over servo/drive_states, servo/setpoints)."""
    return run_nodes(lambda: [TrajectoryStreamerNode()], args,
                     lambda: MultiThreadedExecutor(num_threads=4))


if __name__ == '__main__':
    raise SystemExit(main())
