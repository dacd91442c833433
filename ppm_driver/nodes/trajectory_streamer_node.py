"""Node ``trajectory_streamer``: action ``move_to`` and topic ``joint_trajectory``.

A thin adapter over ppm_driver.motion. A malformed goal (unknown named pose, a velocity
scaling outside its range, a bad ``target_type`` or ``space``, a target far outside the
workspace) is rejected in the goal callback with the reason in the log. An accepted goal is
planned and checked by the motion layer before anything moves; a rejected plan aborts it
(``REJECTED`` or ``INVALID_GOAL`` with the reason) and the axes stay where they are. The motion
layer's TrajectoryStreamer runs in its own thread at ``rates.stream_hz`` (StreamerRunner); this
node turns goals into targets and results into action results:

* a new goal (or a joint_trajectory message) while one moves preempts it: the motion layer
  replans from the current position, velocity and acceleration; the old goal ends PREEMPTED.
  Goals registered with :meth:`~TrajectoryStreamerNode.register_yielding_goal` (the demo
  cycle) never preempt another client's goal: they end REJECTED instead;
* cancel decelerates to rest (jerk-limited) and the goal ends canceled;
* a quick stop (servo_interface ``stop``) ends the goal STOPPED at once, a drive fault
  DRIVE_FAULT (the drives stop themselves); a guard trip stops jerk-limited and ends TRIPPED.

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
from rclpy.node import Node
from rclpy.time import Time
from trajectory_msgs.msg import JointTrajectory

from ppm_driver import kinematics, motion, servo
from ppm_driver.cell.errors import CellError
from ppm_driver.cell.hub import DriveHub
from ppm_driver.cell.sync_clock import feedback_delay_cycles, SyncClock
from ppm_driver.motion import (MonotonicClock, MotionResult, MotionSpace, Planner, ResultCode,
                               StreamerRunner, TrajectoryStreamer)
from ppm_driver.nodes import goals
from ppm_driver.nodes.errors import (DrivesUnavailableError, GoalError, NodeError,
                                     ParameterError)
from ppm_driver.nodes.params.catalog import known_parameter_names
from ppm_driver.nodes.params.spec import check_overrides, declare_parameters, NODE_OPTIONS
from ppm_driver.nodes.params.trajectory_streamer import (
    BASE_PARAMETERS, motion_parameters, NODE_NAME, named_pose_parameters, with_named_poses)
from ppm_driver.nodes.runtime.runner import checked, run_nodes
from ppm_driver.nodes.topic_drives import drive_states_of, TopicDrives

JOINT_NAMES = goals.JOINT_NAMES
#: Executor threads of the node on its own: goals in execution, feedback, joint_trajectory.
EXECUTOR_THREADS = 6

RESULT_CODES = {
    ResultCode.SUCCEEDED: MoveTo.Result.SUCCESSFUL,
    ResultCode.CANCELED: MoveTo.Result.CANCELED,
    ResultCode.PREEMPTED: MoveTo.Result.PREEMPTED,
    ResultCode.ABORTED: MoveTo.Result.DRIVE_FAULT,       # abort(): a fault, unless STOPPED
    ResultCode.AXIS_FAULT: MoveTo.Result.DRIVE_FAULT,
    ResultCode.GUARD_TRIPPED: MoveTo.Result.TRIPPED,
    ResultCode.PATH_TOLERANCE_VIOLATED: MoveTo.Result.TRIPPED,
    ResultCode.GOAL_TOLERANCE_VIOLATED: MoveTo.Result.TRIPPED,
    ResultCode.RUCKIG_ERROR: MoveTo.Result.TRIPPED,
    ResultCode.SETPOINT_REFUSED: MoveTo.Result.SETPOINT_REFUSED,
}


class TrajectoryStreamerNode(Node):
    """MoveTo action server and JointTrajectory subscriber streaming to the drives.

    :param drives: cell.DriveHub shared in-process (bringup); None: TopicDrives over
        ``servo/drive_states`` and ``servo/setpoints`` to a servo_interface in another process.
    :param position_limits: the drives' software limits, (lower, upper) [m] per slider; plans
        keep inside them and the geometry's strokes (None: the strokes only).
    """

    #: Python loggers of the libraries this node runs, and their child logger names.
    LIBRARY_LOGGERS = {'ppm_driver.motion': 'motion'}

    def __init__(self, drives: Optional[DriveHub] = None,
                 position_limits: Optional[Tuple[Tuple[float, float], ...]] = None,
                 **kwargs) -> None:
        super().__init__(NODE_NAME, **NODE_OPTIONS, **kwargs)
        values = declare_parameters(self, BASE_PARAMETERS)
        config = motion.load_motion_config(values['motion_config'])
        geometry = kinematics.load_geometry(values['geometry'])
        values.update(declare_parameters(self, motion_parameters(config)))
        values.update(declare_parameters(self, named_pose_parameters(geometry)))
        self.geometry = with_named_poses(geometry, values)
        self.min_speed_scaling = values['goals.min_velocity_scaling']
        if values['speed_scaling'] < self.min_speed_scaling:
            raise ParameterError(
                f"parameter 'speed_scaling': {values['speed_scaling']} is below "
                f"goals.min_velocity_scaling {self.min_speed_scaling}")
        self.config = dataclasses.replace(
            config.with_control_rate(values['rates.stream_hz']),
            speed_scaling=values['speed_scaling'], min_speed_scaling=self.min_speed_scaling,
            max_plan_duration=values['goals.max_duration'],
            tolerances=motion.Tolerances(values['tolerances.path'], values['tolerances.goal'],
                                         values['tolerances.goal_time'],
                                         feedback_delay_cycles(drives, config.tolerances)),
            joint_limits=motion.Limits(values['limits.max_velocity'],
                                       values['limits.max_acceleration'],
                                       values['limits.max_jerk']))
        self.drives = drives if drives is not None else TopicDrives(
            self, values['rates.state_hz'])
        self._feedback_period = 1.0 / values['rates.feedback_hz']
        self._results: Dict[int, MotionResult] = {}
        self._topic_goals: Set[int] = set()
        self._forced_codes: Dict[int, int] = {}       # goal id -> MoveTo code (quick stop)
        self._yielding: Set[bytes] = set()             # action goal UUIDs that never preempt
        self._yielding_motions: Set[int] = set()       # their motion goal ids
        self._results_changed = threading.Condition()
        self._command_lock = threading.Lock()
        self._delayed_start: Optional[threading.Timer] = None
        lookahead_cycles = math.ceil(values['preemption_lookahead'] * values['rates.stream_hz'])
        planner = Planner(self.geometry, self.config, position_limits=position_limits)
        self.streamer = TrajectoryStreamer(planner, self.drives,
                                           on_result=self._on_result,
                                           lookahead_cycles=lookahead_cycles)
        self.drives.add_fault_listener(self._on_fault)
        if isinstance(drives, DriveHub):
            drives.add_stop_listener(self._on_quick_stop)
        clock = SyncClock(drives) if isinstance(drives, DriveHub) else MonotonicClock()
        self.runner = StreamerRunner(self.streamer, clock).start()
        group = ReentrantCallbackGroup()
        self._action_server = ActionServer(
            self, MoveTo, 'move_to', execute_callback=self._execute,
            goal_callback=self._on_goal_request,
            cancel_callback=lambda goal: CancelResponse.ACCEPT, callback_group=group)
        self.create_subscription(JointTrajectory, 'joint_trajectory', self._on_trajectory, 10,
                                 callback_group=group)
        self.ready_message = (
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

    def _on_quick_stop(self, reason: str) -> None:
        self._cancel_delayed_start()
        goal_id = self.streamer.active_goal_id
        if goal_id is not None:
            self._forced_codes[goal_id] = MoveTo.Result.STOPPED
        self.streamer.abort(reason)

    # ------------------------------------------------------------------ goals
    def register_yielding_goal(self, goal_uuid: bytes) -> None:
        """Mark an action goal (by UUID) as one that never preempts another client's goal."""
        self._yielding.add(bytes(goal_uuid))

    def _on_goal_request(self, goal: MoveTo.Goal) -> GoalResponse:
        try:
            goals.parse_goal(goal, self.geometry, self.min_speed_scaling)
        except GoalError as error:
            self.get_logger().warning(f'move_to goal rejected: {error}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def not_ready_reason(self) -> Optional[str]:
        """Return why the drives cannot move now, or None when they can."""
        snapshot = drive_states_of(self.drives)
        enable = self.resolve_service_name('enable')
        if snapshot is None:
            return ('drives not available: servo_interface not configured (ros2 lifecycle set '
                    f'{self.get_namespace().rstrip("/")}/servo_interface configure)')
        if snapshot.faults:
            return (f'drive fault latched ({snapshot.faults[0]}): call '
                    f'{self.resolve_service_name("reset_fault")}, then {enable}')
        if not snapshot.enabled:
            return f'drives not enabled (servo_interface not active): call {enable}'
        return None

    def start_motion(self, waypoints: List, space: MotionSpace, scaling: Optional[float],
                     yielding: bool = False) -> Tuple[Optional[int], int, str]:
        """Plan and start a motion; return (goal id or None, MoveTo error code, reason)."""
        reason = self.not_ready_reason()
        if reason is not None:
            return None, MoveTo.Result.NOT_READY, reason
        try:
            with self._command_lock:
                active = self.streamer.active_goal_id
                if yielding and active is not None and active not in self._yielding_motions:
                    return (None, MoveTo.Result.REJECTED,
                            f'another client\'s goal {active} is running (this goal yields)')
                self._cancel_delayed_start()
                goal_id = self.streamer.start(waypoints, space, scaling)
                if yielding:
                    self._yielding_motions.add(goal_id)
                return goal_id, 0, ''
        except motion.PlanRejectedError as error:
            return None, MoveTo.Result.REJECTED, str(error)
        except (motion.InvalidTargetError, kinematics.KinematicsError) as error:
            return None, MoveTo.Result.INVALID_GOAL, str(error)
        except motion.RuckigError as error:
            return None, MoveTo.Result.REJECTED, f'no trajectory to this target: {error}'
        except DrivesUnavailableError as error:
            return None, MoveTo.Result.NOT_READY, str(error)

    def _execute(self, goal_handle) -> MoveTo.Result:
        try:
            spec = goals.parse_goal(goal_handle.request, self.geometry, self.min_speed_scaling)
        except GoalError as error:
            return self._refuse(goal_handle, MoveTo.Result.INVALID_GOAL, str(error))
        yielding = bytes(goal_handle.goal_id.uuid) in self._yielding
        self._yielding.discard(bytes(goal_handle.goal_id.uuid))
        goal_id, code, reason = self.start_motion([spec.target], spec.space,
                                                  spec.speed_scaling, yielding)
        if goal_id is None:
            return self._refuse(goal_handle, code, reason)
        self.get_logger().info(f'move_to {goals.describe(spec.target)} ({spec.space.value}): '
                               f'goal {goal_id}')
        result = self._follow(goal_handle, goal_id)
        self._yielding_motions.discard(goal_id)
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
        code = self._forced_codes.pop(result.goal_id, None) \
            or RESULT_CODES.get(result.code, MoveTo.Result.TRIPPED)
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
        except (NodeError, CellError, servo.ServoError):
            return (math.nan,) * 3

    # ------------------------------------------------------------------ joint_trajectory
    def _on_trajectory(self, message: JointTrajectory) -> None:
        try:
            waypoints = goals.trajectory_waypoints(message)
        except GoalError as error:
            self.get_logger().error(f'joint_trajectory refused: {error}')
            return
        if not waypoints:
            self._cancel_delayed_start()
            self.streamer.stop()
            self.get_logger().info('joint_trajectory without points: stopping and holding')
            return
        start = Time.from_msg(message.header.stamp)
        delay = 0.0 if start.nanoseconds == 0 else \
            (start - self.get_clock().now()).nanoseconds * 1e-9
        if delay < 0.0 and -delay > goals.trajectory_duration(message):
            self.get_logger().error(f'joint_trajectory refused: it ended {-delay:.3f} s ago '
                                    '(header.stamp + last time_from_start is in the past)')
            return
        if delay > 0.0:
            with self._command_lock:
                self._cancel_delayed_start()
                timer = threading.Timer(delay, self._start_trajectory, args=(waypoints,))
                timer.daemon = True
                self._delayed_start = timer
                timer.start()
            self.get_logger().info(f'joint_trajectory with {len(waypoints)} points starts in '
                                   f'{delay:.3f} s (header.stamp)')
            return
        self._start_trajectory(waypoints)

    def _cancel_delayed_start(self) -> None:
        timer, self._delayed_start = self._delayed_start, None
        if timer is not None:
            timer.cancel()

    def _start_trajectory(self, waypoints: List) -> None:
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

    # ------------------------------------------------------------------ shutdown
    def prepare_shutdown(self) -> None:
        """End every goal and stop the streaming thread (before the executors stop)."""
        self._cancel_delayed_start()
        self.streamer.abort('node shutting down')
        self.runner.shutdown()

    def destroy_node(self) -> None:
        """Stop the streaming thread, then destroy the node."""
        self.prepare_shutdown()
        self._action_server.destroy()
        super().destroy_node()


def main(args: Optional[List[str]] = None) -> int:
    """Run trajectory_streamer on its own (drives over servo/drive_states, servo/setpoints)."""
    return run_nodes(lambda: [checked(TrajectoryStreamerNode(), lambda node: check_overrides(
        [node], known_parameter_names(node.geometry)))], args, threads=EXECUTOR_THREADS,
        usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
