"""End to end: the sorting supervisor (this test process) drives ``bringup --sim`` over DDS.

One bringup of the sorting cell in namespace ``sim_cell`` for the module, at the cell's timing
(500 Hz SYNC, 5 mm windows, the cell's supervision) and 0.3 of its speed; the fake CiA 402
drives run in a child process of it on the ppm_ipc bus (or a free vcan), the setpoints reach
them as CAN frames, and their own positions come back on ``sim/drive_positions``. The tests
run in file order and each starts from where the previous one left the platform; the fault
test comes last.
"""

import math
import re
import time
from types import SimpleNamespace

import pytest
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from ppm_interfaces.action import MoveTo
from ppm_interfaces.msg import PlatformState
from ppm_interfaces.srv import InjectFault
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import MarkerArray

from rclpy.duration import Duration as RclpyDuration

from ppm_driver import kinematics
from support.messages import fresh as fresh_message, now, stamp_of
from support.realtime import fifo_permitted, SCHED_FIFO_POLICY, thread_policies

NAMESPACE = '/sim_cell'
#: Goal tolerance of the motion config is 0.5 mm; the drives report whole micrometres.
POSITION_TOLERANCE = 1e-3
#: Goals run at 0.3 of the cell's speed: at full speed a bringup stalled beyond the streamer's
#: lead (100 ms) on this shared, loaded 2-core machine trips the 5 mm windows (bringup --sim
#: itself runs at full speed; see docs/nodes.md).
SLOW = 0.3
#: Speed scaling of the moves a test interrupts (cancel, fault): long enough that the
#: interruption lands mid-motion even when this process sees the motion late.
SLOWER = 0.1
#: Largest slider acceleration [m/s^2] of the trajectories (config/ppm_driver.yaml) ...
MAX_ACCELERATION = 4.5
#: ... and the slack allowed for sampling over DDS when checking continuity.
ACCELERATION_SLACK = 3.0
MOTION_TIMEOUT = 30.0
#: [s] longest wait for the fake drives to stand still after a goal ended (they lag; on a
#: loaded machine more than 5 s after a stop).
SETTLE_TIMEOUT = 15.0
#: [s] positions stamped this long before a delayed start must still be the start.
DELAYED_START_MARGIN = 0.1
#: Longest wait for a message published after the call [s] (a loaded machine may take 10 s).
FRESH_TIMEOUT = 30.0
#: How the driver logs the end of a joint_trajectory goal.
TOPIC_GOAL_END = re.compile(r'joint_trajectory goal \d+ (done|ended: [a-z_]+)')
#: [s] longest wait for rest after a fault: the quick stop acts at once.
FAULT_STOP_TIMEOUT = 2.0


@pytest.fixture(scope='module')
def geometry():
    """Return the sorting cell geometry."""
    return kinematics.load_geometry('sorting_cell')


@pytest.fixture(scope='module')
def cell(start_bringup, make_supervisor):
    """Start one simulated cell and subscribe to everything the tests look at."""
    process = start_bringup('--namespace', NAMESPACE.strip('/'), '--speed-scaling', str(SLOW))
    supervisor = make_supervisor(NAMESPACE)
    supervisor.wait_for_service(Trigger, 'enable')
    return SimpleNamespace(
        process=process, supervisor=supervisor,
        move_to=supervisor.action(MoveTo, 'move_to'),
        joint_states=supervisor.record(JointState, 'joint_states', depth=500),
        sim_positions=supervisor.record(JointState, 'sim/drive_positions', depth=500),
        trajectory=supervisor.node.create_publisher(JointTrajectory, 'joint_trajectory', 10))


def ik(geometry, name: str):
    """Return the joints [m] of a named pose."""
    return list(kinematics.solve_inverse(geometry, geometry.named_poses[name]).as_array())


def fresh(recorder, timeout: float = FRESH_TIMEOUT):
    """Return a message received and stamped after this call (support.messages.fresh)."""
    return fresh_message(recorder, timeout)


def topic_goal_outcomes(process) -> list:
    """Return how the joint_trajectory goals ended so far ('done', 'ended: <reason>')."""
    return TOPIC_GOAL_END.findall(process.log())


def next_topic_goal_outcome(process, seen: int, timeout: float = MOTION_TIMEOUT) -> str:
    """Return the outcome of the first joint_trajectory goal ending after ``seen`` had."""
    deadline = time.monotonic() + timeout
    while True:
        outcomes = topic_goal_outcomes(process)
        if len(outcomes) > seen:
            return outcomes[seen]
        assert time.monotonic() < deadline, 'no joint_trajectory goal ended'
        time.sleep(0.1)


def platform_state(cell) -> PlatformState:
    """Return a platform_state published after this call."""
    with cell.supervisor.recording(PlatformState, 'platform_state') as recorder:
        return fresh(recorder)


def wait_until_at(recorder, joints, timeout: float = MOTION_TIMEOUT):
    """Wait for a JointState within POSITION_TOLERANCE of ``joints``; return it (or None)."""
    return recorder.wait_for(
        lambda m: all(abs(a - b) <= POSITION_TOLERANCE for a, b in zip(m.position, joints)),
        timeout)


def move(cell, feedback=None, **fields):
    """Send a MoveTo goal; return its goal handle (accepted)."""
    return cell.supervisor.send_goal(MoveTo, 'move_to', MoveTo.Goal(**fields), feedback)


def result_of(handle, timeout: float = MOTION_TIMEOUT):
    """Wait for a goal's end; return (status, MoveTo.Result)."""
    future = handle.get_result_async()
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f'no result within {timeout} s')
        time.sleep(0.01)
    return future.result().status, future.result().result


def wait_for_progress(feedback: list, progress: float, timeout: float = MOTION_TIMEOUT):
    """Wait until a feedback message reports at least ``progress``."""
    deadline = time.monotonic() + timeout
    while not any(f.feedback.progress >= progress for f in list(feedback)):
        assert time.monotonic() < deadline, f'progress {progress} not reached'
        time.sleep(0.01)


def standing_still(recorder, seconds: float = 0.5) -> bool:
    """Whether the positions of two messages ``seconds`` apart agree to 10 um."""
    first = fresh(recorder).position
    time.sleep(seconds)
    second = fresh(recorder).position
    return all(abs(a - b) < 1e-5 for a, b in zip(first, second))


def comes_to_rest(recorder, timeout: float = SETTLE_TIMEOUT) -> bool:
    """Whether the drives stand still within ``timeout`` [s].

    The fake drives follow their setpoints with a lag: after a goal has ended within its
    tolerance they settle for a moment, longer on a loaded machine.
    """
    deadline = time.monotonic() + timeout
    while not standing_still(recorder):
        if time.monotonic() > deadline:
            return False
    return True


def resting_position(recorder) -> list:
    """Return the drives' position once they stand still (the start of a no-motion check)."""
    assert comes_to_rest(recorder), f'the drives did not come to rest in {SETTLE_TIMEOUT} s'
    return list(fresh(recorder).position)


def continuity_violations(messages) -> list:
    """Return the samples whose velocity change exceeds the acceleration limit (+ slack)."""
    bad = []
    for before, after in zip(messages, messages[1:]):
        dt = (after.header.stamp.sec - before.header.stamp.sec
              + (after.header.stamp.nanosec - before.header.stamp.nanosec) * 1e-9)
        if dt <= 0.0:
            continue
        allowed = ACCELERATION_SLACK * MAX_ACCELERATION * dt + 0.01
        for v0, v1 in zip(before.velocity, after.velocity):
            if abs(v1 - v0) > allowed:
                bad.append((dt, v0, v1))
    return bad


def drive_status(diagnostics: DiagnosticArray, axis: str) -> DiagnosticStatus:
    """Return the /diagnostics status of one drive of this cell."""
    return next(s for s in diagnostics.status
                if s.name.startswith(NAMESPACE) and s.name.endswith(f'drive {axis}'))


def trigger(cell, name: str) -> Trigger.Response:
    """Call a std_srvs/Trigger service of the cell."""
    return cell.supervisor.call(Trigger, name, timeout=20.0)


# ----------------------------------------------------------------------------------- tests

def test_the_threads_that_serve_the_cycle_run_at_sched_fifo(cell):
    """The streamer, CAN receive and supervisor threads of bringup: SCHED_FIFO 40; main not."""
    if not fifo_permitted():
        pytest.skip('SCHED_FIFO is not permitted here (no CAP_SYS_NICE)')
    fresh(cell.joint_states)                  # enabled and streaming: the clock has attached
    pid = cell.process.process.pid
    policies = thread_policies(pid)
    at_master_priority = [tid for tid, (policy, priority) in policies.items()
                          if policy == SCHED_FIFO_POLICY and priority == 40]
    assert len(at_master_priority) == 3, policies
    assert policies[pid] == (0, 0)


def test_state_topics_show_the_start_pose(cell, geometry):
    """joint_states, platform_pose, platform_state, markers, diagnostics at the start pose."""
    home = ik(geometry, 'home')
    joints = fresh(cell.joint_states)
    assert list(joints.name) == ['slider_1', 'slider_2', 'slider_3']
    assert list(joints.position) == pytest.approx(home, abs=POSITION_TOLERANCE)
    pose = geometry.named_poses['home']
    with cell.supervisor.recording(PoseStamped, 'platform_pose') as platform_pose:
        message = fresh(platform_pose)
    assert (message.pose.position.y, message.pose.position.z) == pytest.approx(
        (pose.y, pose.z), abs=POSITION_TOLERANCE)
    assert message.pose.orientation.y == pytest.approx(math.sin(pose.beta / 2), abs=1e-3)
    state = platform_state(cell)
    assert (state.working_mode.u, state.working_mode.w, state.working_mode.v) == (
        geometry.working_mode.u, geometry.working_mode.w, geometry.working_mode.v)
    assert state.margins.level in ('ok', 'warn') and state.margins.stroke > 0.0
    assert [d.state for d in state.drives] == ['OPERATION ENABLED'] * 3
    with cell.supervisor.recording(MarkerArray, 'markers') as markers:
        message = fresh(markers)
    assert {m.ns for m in message.markers} == {'rails', 'links', 'joints'}
    assert all(m.points for m in message.markers)
    with cell.supervisor.recording(DiagnosticArray, '/diagnostics') as recorder:
        diagnostics = recorder.wait_for(
            lambda m: any(s.name.startswith(NAMESPACE) for s in m.status), 10.0)
    assert diagnostics is not None
    assert all(drive_status(diagnostics, axis).level == DiagnosticStatus.OK
               for axis in ('y1', 'y2', 'y3'))


def test_lifecycle_node_is_active(cell):
    """servo_interface is a managed node in state active."""
    state = cell.supervisor.call(GetState, 'servo_interface/get_state')
    assert state.current_state.label == 'active'


def test_move_to_named_pose_reaches_the_ik_joints(cell, geometry):
    """move_to pick: feedback arrives, the action succeeds, joint_states and drives end there."""
    feedback = []
    handle = move(cell, feedback=feedback.append, named_pose='pick')
    status, result = result_of(handle)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
    assert result.error_code == MoveTo.Result.SUCCESSFUL and result.duration > 0.0
    pick = ik(geometry, 'pick')
    assert list(result.final_joints) == pytest.approx(pick, abs=POSITION_TOLERANCE)
    assert feedback, 'no feedback'
    progress = [f.feedback.progress for f in feedback]
    assert progress == sorted(progress) and 0.0 < progress[-1] <= 1.0
    assert feedback[0].feedback.time_remaining >= feedback[-1].feedback.time_remaining
    assert all(math.isfinite(f.feedback.z) for f in feedback)
    assert wait_until_at(cell.joint_states, pick) is not None
    assert wait_until_at(cell.sim_positions, pick) is not None


def test_second_goal_preempts_the_first_smoothly(cell, geometry):
    """A new goal mid-motion replaces the first; no fault, continuous velocities, at target."""
    cell.joint_states.clear()
    feedback = []
    first = move(cell, feedback=feedback.append, named_pose='chute_left',
                 velocity_scaling=SLOW)
    wait_for_progress(feedback, 0.3)
    home = geometry.named_poses['home']
    second = move(cell, target_type=MoveTo.Goal.TARGET_POSE, y=home.y, z=home.z,
                  beta=home.beta, velocity_scaling=SLOW)
    first_status, first_result = result_of(first)
    assert first_status == GoalStatus.STATUS_ABORTED
    assert first_result.error_code == MoveTo.Result.PREEMPTED, first_result.error_string
    status, result = result_of(second)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
    target = ik(geometry, 'home')
    assert wait_until_at(cell.sim_positions, target) is not None
    assert not platform_state(cell).drives[0].fault
    assert continuity_violations(list(cell.joint_states.messages)) == []


def test_unreachable_goal_is_rejected_and_nothing_moves(cell):
    """A pose outside the workspace: aborted with the reason, the drives stay put."""
    before = resting_position(cell.sim_positions)
    status, result = result_of(move(cell, target_type=MoveTo.Goal.TARGET_POSE, y=0.0, z=5.0,
                                    beta=0.0))
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == MoveTo.Result.INVALID_GOAL
    assert 'outside the workspace' in result.error_string
    time.sleep(0.3)
    assert list(fresh(cell.sim_positions).position) == pytest.approx(list(before), abs=1e-6)


def test_goal_through_a_singularity_is_rejected_and_nothing_moves(cell):
    """A tilt to -45 deg at z = 0.5 m needs C3 below B3 (past a parallel singularity): refused."""
    before = resting_position(cell.sim_positions)
    status, result = result_of(move(cell, target_type=MoveTo.Goal.TARGET_POSE, y=0.0, z=0.5,
                                    beta=-math.pi / 4, space=MoveTo.Goal.SPACE_CARTESIAN))
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == MoveTo.Result.INVALID_GOAL
    assert 'needs assembly mode (m=+1, n=-1' in result.error_string
    time.sleep(0.3)
    assert list(fresh(cell.sim_positions).position) == pytest.approx(list(before), abs=1e-6)


@pytest.mark.parametrize('fields, reason', [
    ({'named_pose': 'no_such_pose'}, 'unknown named pose'),
    ({'named_pose': 'pick', 'velocity_scaling': 5.0}, 'velocity_scaling'),
    ({'named_pose': 'pick', 'velocity_scaling': -1.0}, 'velocity_scaling'),
    ({'named_pose': 'pick', 'velocity_scaling': math.nan}, 'velocity_scaling'),
    ({'named_pose': 'pick', 'velocity_scaling': 1e-4}, 'velocity_scaling'),
    ({'target_type': 7}, 'target_type'),
    ({'named_pose': 'pick', 'space': 9}, 'space'),
    ({'target_type': MoveTo.Goal.TARGET_POSE, 'y': math.inf, 'z': 0.6}, 'finite'),
])
def test_malformed_goals_are_rejected_in_the_goal_callback(cell, fields, reason):
    """A malformed goal is rejected before it is accepted; the reason is in the log."""
    handle = cell.supervisor.send_goal(MoveTo, 'move_to', MoveTo.Goal(**fields),
                                       expect_accepted=False)
    assert not handle.accepted
    assert cell.process.wait_for_log('move_to goal rejected', 5.0)
    rejected = [line for line in cell.process.log().splitlines()
                if 'move_to goal rejected' in line]
    assert reason in rejected[-1]


def test_cancel_mid_motion_stops_jerk_limited(cell, geometry):
    """Cancel: the action reports canceled, the sliders decelerate and stop short of it."""
    start = fresh(cell.sim_positions).position
    target = ik(geometry, 'chute_left')
    cell.joint_states.clear()
    feedback = []
    handle = move(cell, feedback=feedback.append, named_pose='chute_left',
                  velocity_scaling=SLOWER)
    wait_for_progress(feedback, 0.3)
    cell.supervisor.cancel(handle)
    status, result = result_of(handle)
    assert status == GoalStatus.STATUS_CANCELED
    assert result.error_code == MoveTo.Result.CANCELED
    assert comes_to_rest(cell.sim_positions)
    stopped = fresh(cell.sim_positions).position
    moving = max(range(3), key=lambda i: abs(target[i] - start[i]))
    low, high = sorted((start[moving], target[moving]))
    assert low + POSITION_TOLERANCE < stopped[moving] < high - POSITION_TOLERANCE
    assert continuity_violations(list(cell.joint_states.messages)) == []
    state = platform_state(cell)
    assert [d.state for d in state.drives] == ['OPERATION ENABLED'] * 3


def test_joint_trajectory_topic_moves_through_its_points(cell, geometry):
    """A JointTrajectory on joint_trajectory is executed to its last point."""
    message = JointTrajectory(joint_names=['slider_3', 'slider_1', 'slider_2'])
    order = [2, 0, 1]
    message.points = [
        JointTrajectoryPoint(positions=[ik(geometry, 'pick')[i] for i in order],
                             time_from_start=Duration(sec=1)),
        JointTrajectoryPoint(positions=[ik(geometry, 'home')[i] for i in order],
                             time_from_start=Duration(sec=3))]
    seen = len(topic_goal_outcomes(cell.process))
    cell.trajectory.publish(message)
    assert wait_until_at(cell.sim_positions, ik(geometry, 'pick')) is not None
    assert wait_until_at(cell.sim_positions, ik(geometry, 'home')) is not None
    assert next_topic_goal_outcome(cell.process, seen) == 'done'


@pytest.mark.parametrize('names, times, reason', [
    (['slider_1', 'slider_1', 'slider_2'], (1, 2), 'more than once'),
    (['slider_1', 'slider_2'], (1, 2), 'missing slider_3'),
    ([], (1, 2), 'missing slider_1'),
    (['slider_1', 'slider_2', 'slider_3'], (1, 1), 'must be later'),
])
def test_malformed_joint_trajectory_is_refused_and_nothing_moves(cell, geometry, names, times,
                                                                 reason):
    """As joint_trajectory_controller: names once each, strictly increasing times."""
    before = resting_position(cell.sim_positions)
    message = JointTrajectory(joint_names=names)
    message.points = [JointTrajectoryPoint(positions=ik(geometry, 'pick')[:len(names) or 3],
                                           time_from_start=Duration(sec=at)) for at in times]
    cell.trajectory.publish(message)
    assert cell.process.wait_for_log(reason, 5.0), cell.process.log()[-2000:]
    time.sleep(0.3)
    assert list(fresh(cell.sim_positions).position) == pytest.approx(list(before), abs=1e-6)


def test_empty_joint_trajectory_stops_and_holds(cell, geometry):
    """An empty trajectory stops the running motion (jerk-limited) and holds there."""
    start = resting_position(cell.sim_positions)
    target = ik(geometry, 'chute_left')
    message = JointTrajectory(joint_names=['slider_1', 'slider_2', 'slider_3'])
    message.points = [JointTrajectoryPoint(positions=target, time_from_start=Duration(sec=10))]
    cell.trajectory.publish(message)
    deadline = time.monotonic() + MOTION_TIMEOUT
    while max(abs(a - b) for a, b in zip(fresh(cell.sim_positions).position, start)) < 0.02:
        assert time.monotonic() < deadline, 'the trajectory did not start'
    cell.trajectory.publish(JointTrajectory())
    assert comes_to_rest(cell.sim_positions)
    held = fresh(cell.sim_positions).position
    assert max(abs(a - b) for a, b in zip(held, target)) > POSITION_TOLERANCE
    time.sleep(0.5)
    assert list(fresh(cell.sim_positions).position) == pytest.approx(list(held), abs=1e-5)


def test_joint_trajectory_stamped_in_the_future_starts_then(cell, geometry):
    """header.stamp in the future delays the start until that time."""
    start = resting_position(cell.sim_positions)
    message = JointTrajectory(joint_names=['slider_1', 'slider_2', 'slider_3'])
    message.header.stamp = (cell.supervisor.node.get_clock().now()
                            + RclpyDuration(seconds=2.0)).to_msg()
    message.points = [JointTrajectoryPoint(positions=ik(geometry, 'home'),
                                           time_from_start=Duration(sec=2))]
    starts_at = stamp_of(message)
    seen = len(topic_goal_outcomes(cell.process))
    sent, published = time.monotonic(), now()
    cell.sim_positions.clear()
    cell.trajectory.publish(message)
    # The drives' own stamps tell what happened before the start (this process may read late).
    waited = cell.sim_positions.wait_for(
        lambda m: stamp_of(m) >= starts_at - DELAYED_START_MARGIN, MOTION_TIMEOUT)
    assert waited is not None, 'no position stamped near the start time'
    before_start = [m for m in list(cell.sim_positions.messages)
                    if published <= stamp_of(m) < starts_at - DELAYED_START_MARGIN]
    assert before_start and stamp_of(before_start[-1]) - published > 1.0
    for early in before_start:
        assert list(early.position) == pytest.approx(list(start), abs=1e-5)
    assert wait_until_at(cell.sim_positions, ik(geometry, 'home')) is not None
    assert next_topic_goal_outcome(cell.process, seen) == 'done'
    assert time.monotonic() - sent > 3.0


def test_deactivated_drives_refuse_motion(cell):
    """After the lifecycle deactivate transition move_to answers NOT_READY; activate again."""
    change = cell.supervisor.call(
        ChangeState, 'servo_interface/change_state',
        ChangeState.Request(transition=Transition(id=Transition.TRANSITION_DEACTIVATE)),
        timeout=20.0)
    assert change.success
    status, result = result_of(move(cell, named_pose='pick'))
    assert result.error_code == MoveTo.Result.NOT_READY and 'enable' in result.error_string
    change = cell.supervisor.call(
        ChangeState, 'servo_interface/change_state',
        ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE)),
        timeout=20.0)
    assert change.success


def test_fault_mid_motion_aborts_stops_and_blocks_enable_until_reset(cell, geometry):
    """A fault injected into drive 2 mid-motion: abort, all axes stop, ERROR, reset needed."""
    feedback = []
    handle = move(cell, feedback=feedback.append, named_pose='chute_right',
                  velocity_scaling=SLOWER)
    wait_for_progress(feedback, 0.2)
    injected = cell.supervisor.call(InjectFault, 'sim/inject_fault',
                                    InjectFault.Request(node_id=2, kind='emcy_fault'))
    assert injected.success, injected.message
    status, result = result_of(handle)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == MoveTo.Result.DRIVE_FAULT, result.error_string
    assert comes_to_rest(cell.sim_positions, timeout=FAULT_STOP_TIMEOUT)
    stopped = fresh(cell.sim_positions).position
    target = ik(geometry, 'chute_right')
    assert max(abs(a - b) for a, b in zip(stopped, target)) > POSITION_TOLERANCE, \
        'the sliders reached the target: the fault did not stop them'
    with cell.supervisor.recording(DiagnosticArray, '/diagnostics') as recorder:
        diagnostics = recorder.wait_for(
            lambda m: any(s.name.startswith(NAMESPACE) and s.name.endswith('drive y2')
                          and s.level == DiagnosticStatus.ERROR for s in m.status), 10.0)
    assert diagnostics is not None, 'no ERROR for drive y2 on /diagnostics'
    assert drive_status(diagnostics, 'y1').level != DiagnosticStatus.ERROR
    refused = trigger(cell, 'enable')
    # The servo layer says what to do in words; the node may add its ROS service names.
    assert not refused.success and 'reset' in refused.message
    status, result = result_of(move(cell, named_pose='home'))
    assert result.error_code == MoveTo.Result.NOT_READY
    reset = trigger(cell, 'reset_fault')
    assert reset.success, reset.message
    enabled = trigger(cell, 'enable')
    assert enabled.success, enabled.message
    status, result = result_of(move(cell, named_pose='home', velocity_scaling=SLOW))
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
