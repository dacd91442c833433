"""End to end: the nodes as separate processes (``ros2 run`` style), drives over topics.

servo_interface hosts the fake drives (sim.enabled) and offers servo/drive_states and
servo/setpoints; state_publisher and trajectory_streamer run in their own processes. The
servo node is started unconfigured and brought up through its lifecycle services. Setpoints
and feedback cross DDS here, so the motion is slow and the path tolerance wide (see docs/nodes.md:
this mode is for commissioning and simulation, bringup for production).
"""

import os

import pytest
from action_msgs.msg import GoalStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from ppm_interfaces.action import MoveTo
from ppm_interfaces.msg import DriveStates
from sensor_msgs.msg import JointState

from ppm_driver import kinematics
from ppm_driver.nodes.params.spec import shipped_parameter_file

NAMESPACE = '/solo'
SIM_RATE = '500.0'


@pytest.fixture(scope='module')
def solo(start_node_process, make_supervisor):
    """Start servo_interface (unconfigured), state_publisher and trajectory_streamer."""
    common = ['--ros-args', '-r', f'__ns:={NAMESPACE}', '--params-file',
              str(shipped_parameter_file())]
    start_node_process('servo_interface_node', *common, '-p', 'sim.enabled:=true',
                       '-p', 'servo_config:=servo_sim', '-p', 'bus.interface:=ppm_ipc',
                       '-p', f'bus.channel:=solo_{os.getpid()}',
                       '-p', f'rates.sync_hz:={SIM_RATE}',
                       '-p', 'drives.following_error_limit:=0.02')
    start_node_process('state_publisher_node', *common)
    start_node_process('trajectory_streamer_node', *common, '-p', f'rates.stream_hz:={SIM_RATE}',
                       '-p', 'speed_scaling:=0.2', '-p', 'tolerances.path:=[0.05, 0.05, 0.05]')
    supervisor = make_supervisor(NAMESPACE)
    supervisor.wait_for_service(ChangeState, 'servo_interface/change_state')
    return supervisor


def change_state(supervisor, transition: int) -> bool:
    """Ask servo_interface for a lifecycle transition."""
    return supervisor.call(ChangeState, 'servo_interface/change_state',
                           ChangeState.Request(transition=Transition(id=transition)),
                           timeout=30.0).success


def test_motion_is_refused_until_the_lifecycle_activates_the_drives(solo):
    """Unconfigured: move_to answers NOT_READY; configure + activate; then it moves."""
    assert solo.call(GetState, 'servo_interface/get_state').current_state.label == \
        'unconfigured'
    handle = solo.send_goal(MoveTo, 'move_to', MoveTo.Goal(named_pose='pick'))
    status, result = solo.result(handle)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == MoveTo.Result.NOT_READY
    assert change_state(solo, Transition.TRANSITION_CONFIGURE)
    with solo.recording(DriveStates, 'servo/drive_states') as drive_states:
        assert change_state(solo, Transition.TRANSITION_ACTIVATE)
        # The streamer, another process, learns it from this topic: the next goal waits for
        # the snapshot that says so (a goal sent at once may still meet the one before).
        assert drive_states.wait_for(lambda m: m.enabled, 10.0) is not None
    assert solo.call(GetState, 'servo_interface/get_state').current_state.label == 'active'


def test_move_over_topics_reaches_the_pose(solo):
    """With the drives in another process, move_to pick ends with joint_states at pick."""
    geometry = kinematics.load_geometry('sorting_cell')
    pick = list(kinematics.solve_inverse(geometry, geometry.named_poses['pick']).as_array())
    joint_states = solo.record(JointState, 'joint_states')
    handle = solo.send_goal(MoveTo, 'move_to', MoveTo.Goal(named_pose='pick'))
    status, result = solo.result(handle)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
    reached = joint_states.wait_for(
        lambda m: all(abs(a - b) < 1e-3 for a, b in zip(m.position, pick)), 10.0)
    assert reached is not None


def test_cleanup_releases_the_drives(solo):
    """Deactivate and clean up: back to unconfigured, motion refused again."""
    states = solo.record(DriveStates, 'servo/drive_states')
    assert change_state(solo, Transition.TRANSITION_DEACTIVATE)
    assert change_state(solo, Transition.TRANSITION_CLEANUP)
    states.clear()
    assert states.wait_for(lambda m: not m.drives and not m.bus_ok, 10.0) is not None
    handle = solo.send_goal(MoveTo, 'move_to', MoveTo.Goal(named_pose='home'))
    status, result = solo.result(handle)
    assert result.error_code == MoveTo.Result.NOT_READY
