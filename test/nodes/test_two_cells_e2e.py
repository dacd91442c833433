"""End to end: two simulated cells in namespaces cell_a and cell_b share one DDS domain.

A goal sent to cell_a moves cell_a's drives only; each cell answers its own services, and their
statuses on the shared /diagnostics topic carry their namespace.
"""

import time

import pytest
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from ppm_interfaces.action import MoveTo
from ppm_interfaces.srv import SolveIK
from sensor_msgs.msg import JointState

from ppm_driver import kinematics
from support.messages import now, stamped_after

TOLERANCE = 1e-3


@pytest.fixture(scope='module')
def cells(start_node_process, start_bringup, make_supervisor):
    """Start cell_a and cell_b side by side; return their supervisors by name."""
    for name in ('cell_a', 'cell_b'):
        start_bringup('--namespace', name, '--speed-scaling', '0.3')
    supervisors = {}
    for name in ('cell_a', 'cell_b'):
        supervisor = make_supervisor(f'/{name}')
        supervisor.wait_for_service(SolveIK, 'solve_ik')
        supervisors[name] = supervisor
    return supervisors


def latest_positions(recorder, timeout: float = 10.0):
    """Return the positions of a message received and stamped after this call."""
    since = now()
    recorder.clear()
    message = recorder.wait_for(lambda m: stamped_after(m, since), timeout)
    assert message is not None
    return list(message.position)


def test_goal_for_one_cell_moves_only_that_cell(cells):
    """cell_a goes to chute_left; cell_b's fake drives and joint_states do not move."""
    geometry = kinematics.load_geometry('sorting_cell')
    target = list(kinematics.solve_inverse(geometry,
                                           geometry.named_poses['chute_left']).as_array())
    a_drives = cells['cell_a'].record(JointState, 'sim/drive_positions')
    b_drives = cells['cell_b'].record(JointState, 'sim/drive_positions')
    b_joints = cells['cell_b'].record(JointState, 'joint_states')
    b_before = latest_positions(b_drives)
    handle = cells['cell_a'].send_goal(MoveTo, 'move_to', MoveTo.Goal(
        named_pose='chute_left', velocity_scaling=0.3))
    status, result = cells['cell_a'].result(handle)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
    # the fake drives follow their setpoints a few cycles late: let them settle on the target
    since = now()
    settled = a_drives.wait_for(
        lambda m: stamped_after(m, since) and all(
            abs(a - b) <= TOLERANCE for a, b in zip(m.position, target)), 10.0)
    assert settled is not None, f'cell_a at {latest_positions(a_drives)}, not at {target}'
    assert latest_positions(b_drives) == pytest.approx(b_before, abs=1e-6)
    assert latest_positions(b_joints) == pytest.approx(b_before, abs=TOLERANCE)


def test_each_cell_answers_under_its_own_names(cells):
    """Both cells serve solve_ik; both publish their own drive statuses on /diagnostics."""
    for name, supervisor in cells.items():
        response = supervisor.call(SolveIK, 'solve_ik', SolveIK.Request(y=0.0, z=0.6, beta=0.0))
        assert response.success, f'{name}: {response.message}'
    diagnostics = cells['cell_a'].record(DiagnosticArray, '/diagnostics')
    seen = set()
    deadline = time.monotonic() + 10.0
    while seen != {'cell_a', 'cell_b'} and time.monotonic() < deadline:
        message = diagnostics.wait_for(lambda _: True, 1.0)
        diagnostics.clear()
        for status in (message.status if message else []):
            seen.update(n for n in ('cell_a', 'cell_b') if status.name.startswith(f'/{n}/'))
    assert seen == {'cell_a', 'cell_b'}
