"""End to end: what a goal may ask, and what the driver does with it (bounds, limits, scaling).

One bringup of a cell whose y2 drive has a software limit of 0.85 m (inside the geometry's
1.5 m stroke) and whose geometry keeps only the middle chutes (the others need y2 > 0.85 m,
which bringup would refuse at start). Its default speed scaling is 0.3.
"""

import math
from types import SimpleNamespace

import pytest
import yaml
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from ppm_interfaces.action import MoveTo
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ppm_driver import kinematics
from ppm_driver.config_paths import find_config

NAMESPACE = '/bounded'
Y2_UPPER = 0.85
DEFAULT_SCALING = 0.3
MOTION_TIMEOUT = 60.0


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Write the cell's geometry (middle chutes only) and servo config (y2 <= 0.85 m)."""
    folder = tmp_path_factory.mktemp('bounded')
    geometry = yaml.safe_load(find_config('geometry/sorting_cell.yaml').read_text())
    geometry['name'] = 'bounded_cell'
    geometry['destinations'] = [d for d in geometry['destinations']
                                if d['name'] in ('chute_left', 'chute_right')]
    (folder / 'bounded_cell.yaml').write_text(yaml.safe_dump(geometry))
    servo = yaml.safe_load(find_config('servo_sim.yaml').read_text())
    servo['eds'] = str(find_config(servo['eds']))
    servo['axes'][1]['upper_limit'] = Y2_UPPER
    (folder / 'servo_bounded.yaml').write_text(yaml.safe_dump(servo))
    return SimpleNamespace(geometry=folder / 'bounded_cell.yaml',
                           servo=folder / 'servo_bounded.yaml')


@pytest.fixture(scope='module')
def cell(start_bringup, make_supervisor, files):
    """Start the bounded cell; return its supervisor."""
    process = start_bringup('--namespace', NAMESPACE.strip('/'), '--geometry',
                            str(files.geometry), '--speed-scaling', str(DEFAULT_SCALING),
                            '--ros-args', '-p', f'servo_config:={files.servo}')
    supervisor = make_supervisor(NAMESPACE)
    supervisor.wait_for_service(Trigger, 'enable')
    return SimpleNamespace(process=process, supervisor=supervisor,
                           geometry=kinematics.load_geometry(str(files.geometry)))


def move(cell, **fields):
    """Send a move_to goal and wait for its end; return (status, result)."""
    handle = cell.supervisor.send_goal(MoveTo, 'move_to', MoveTo.Goal(**fields))
    return cell.supervisor.result(handle, MOTION_TIMEOUT)


def test_a_goal_beyond_a_drive_limit_is_rejected_before_anything_moves(cell):
    """y2 would need 0.941 m > 0.85 m: REJECTED naming y2 and the limit; nothing moved."""
    status, result = move(cell, named_pose='home')
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
    pose = kinematics.Pose(0.2, 0.6, 0.0)
    assert kinematics.solve_inverse_checked(cell.geometry, pose).y2 > Y2_UPPER
    status, result = move(cell, target_type=MoveTo.Goal.TARGET_POSE, y=pose.y, z=pose.z,
                          beta=pose.beta)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == MoveTo.Result.REJECTED, result.error_string
    assert 'y2' in result.error_string and '0.85' in result.error_string
    home = kinematics.solve_inverse_checked(cell.geometry, cell.geometry.named_poses['home'])
    assert list(result.final_joints) == pytest.approx(list(home.as_array()), abs=1e-3)


def test_a_goal_of_another_assembly_branch_is_an_invalid_goal(cell):
    """The joints of the IK would put the platform elsewhere: INVALID_GOAL naming the mode."""
    status, result = move(cell, target_type=MoveTo.Goal.TARGET_POSE, y=0.0, z=0.2, beta=0.0)
    assert result.error_code == MoveTo.Result.INVALID_GOAL, result.error_string
    assert 'assembly mode' in result.error_string


def test_a_goal_own_scaling_does_not_stick(cell):
    """After a goal at 0.6, a goal with 0 runs at the speed_scaling parameter again."""
    _, first = move(cell, named_pose='pick')
    _, back = move(cell, named_pose='home')
    _, fast = move(cell, named_pose='pick', velocity_scaling=2 * DEFAULT_SCALING)
    _, again = move(cell, named_pose='home')
    assert fast.duration < 0.9 * back.duration
    assert again.duration == pytest.approx(back.duration, rel=0.02)
    assert first.error_code == back.error_code == fast.error_code == again.error_code == 0


def test_a_trajectory_longer_than_allowed_is_refused_at_once(cell):
    """A joint_trajectory asking 7,000 s per point exceeds goals.max_duration: refused."""
    home = kinematics.solve_inverse_checked(cell.geometry, cell.geometry.named_poses['home'])
    pick = kinematics.solve_inverse_checked(cell.geometry, cell.geometry.named_poses['pick'])
    message = JointTrajectory(joint_names=['slider_1', 'slider_2', 'slider_3'])
    message.points = [JointTrajectoryPoint(positions=list(target.as_array()),
                                           time_from_start=Duration(sec=7000 * (index + 1)))
                      for index, target in enumerate((pick, home, pick, home, pick))]
    publisher = cell.supervisor.node.create_publisher(JointTrajectory, 'joint_trajectory', 10)
    publisher.publish(message)
    assert cell.process.wait_for_log('max_plan_duration', 30.0), cell.process.log()[-2000:]
    status, result = move(cell, named_pose='pick')
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string


def test_homing_in_simulation_ends_where_the_cell_can_move(cell):
    """disable, home, enable, move: the homing (method 35) keeps a usable configuration."""
    for name in ('disable', 'home', 'enable'):
        answer = cell.supervisor.call(Trigger, name, timeout=30.0)
        assert answer.success, f'{name}: {answer.message}'
    status, result = move(cell, named_pose='chute_left')
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
    target = kinematics.solve_inverse_checked(cell.geometry,
                                              cell.geometry.named_poses['chute_left'])
    assert list(result.final_joints) == pytest.approx(list(target.as_array()), abs=1e-3)
    assert all(math.isfinite(value) for value in result.final_joints)
