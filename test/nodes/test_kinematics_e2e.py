"""End to end: ``bringup --sim --geometry paper_example`` answers the paper's Tables 1 and 2.

One bringup process for the module, in the default namespace ``ppm``; the test process is the
client (rclpy over loopback DDS). Also: the driver's ROS names exist, bad requests are answered
with a reason, and a node with a bad parameter refuses to start naming it.
"""

import math

import pytest
from ppm_interfaces.srv import SolveFK, SolveIK

from ppm_driver import kinematics

# Section 4.3 of the paper, in metres and radians.
TABLE2_POSE = (-0.08459, 0.42872, 0.3045)
TABLE2_STARRED = (-0.24459, 0.30332, -0.2522789)          # #4*, (u, w, v) = (+1, -1, -1)
TABLE2_REAL_Y2_Y3 = {(0.30332, 0.0830989), (0.30332, -0.2522789),
                     (-0.1525, 0.0830989), (-0.1525, -0.2522789)}
TABLE1_JOINTS = (-0.24459, 0.30332, -0.25226)
TABLE1_STARRED = (-0.08459, 0.4287203, 0.3045)             # #1*, (m, n, q) = (+1, +1, -1)
TABLE1_REAL = {(0.4287203, 0.3045), (0.4287203, -0.4912),
               (-0.2287203, 0.4912), (-0.2287203, -0.3045)}
# The tables print 4 decimals of mm and rad from rounded inputs: 1e-6 m, 1e-4 rad.
LENGTH_TOLERANCE = 1e-6
ANGLE_TOLERANCE = 1e-4

ISSUE_NAMES = {
    'services': ['/ppm/solve_ik', '/ppm/solve_fk', '/ppm/enable', '/ppm/disable', '/ppm/home',
                 '/ppm/stop', '/ppm/reset_fault', '/ppm/move_to/_action/send_goal'],
    'topics': ['/ppm/joint_states', '/ppm/platform_pose', '/ppm/platform_state',
               '/ppm/markers', '/diagnostics'],
}


@pytest.fixture(scope='module')
def paper():
    """Return the paper_example geometry (for the library's own answers)."""
    return kinematics.load_geometry('paper_example')


@pytest.fixture(scope='module')
def supervisor(start_bringup, make_supervisor):
    """Return a client of a bringup of paper_example in namespace ppm."""
    start_bringup('--geometry', 'paper_example')
    client = make_supervisor('/ppm')
    client.wait_for_service(SolveIK, 'solve_ik')
    client.wait_for_service(SolveFK, 'solve_fk')
    return client


def solve_ik(supervisor, y, z, beta, all_modes=False) -> SolveIK.Response:
    """Call /ppm/solve_ik."""
    return supervisor.call(SolveIK, 'solve_ik',
                           SolveIK.Request(y=y, z=z, beta=beta, all_modes=all_modes))


def solve_fk(supervisor, y1, y2, y3, all_modes=False) -> SolveFK.Response:
    """Call /ppm/solve_fk."""
    return supervisor.call(SolveFK, 'solve_fk',
                           SolveFK.Request(y1=y1, y2=y2, y3=y3, all_modes=all_modes))


def test_solve_ik_returns_table_2_starred_joints(supervisor, paper):
    """Table 2's pose gives its starred joints, equal to the library's own answer."""
    response = solve_ik(supervisor, *TABLE2_POSE)
    assert response.success, response.message
    own = kinematics.solve_inverse(paper, kinematics.Pose(*TABLE2_POSE)).as_array()
    assert list(response.joints) == pytest.approx(list(own), abs=1e-9)
    assert list(response.joints) == pytest.approx(TABLE2_STARRED, abs=LENGTH_TOLERANCE)
    mode = response.working_mode
    assert (mode.u, mode.w, mode.v) == (1, -1, -1)
    assert response.margins.level in ('ok', 'warn') and response.margins.parallel_theta > 0.2


def test_solve_ik_all_modes_has_table_2_real_and_imaginary_entries(supervisor):
    """All eight working modes: four real ones as in Table 2, four not real (NaN)."""
    response = solve_ik(supervisor, *TABLE2_POSE, all_modes=True)
    assert response.success and len(response.solutions) == 8
    real = [s for s in response.solutions if s.real]
    assert len(real) == 4
    assert all(all(math.isnan(v) for v in s.joints) for s in response.solutions if not s.real)
    found = sorted((round(s.joints[1], 5), round(s.joints[2], 6)) for s in real)
    for (y2, y3), (table_y2, table_y3) in zip(found, sorted(TABLE2_REAL_Y2_Y3)):
        assert y2 == pytest.approx(table_y2, abs=1e-5)
        assert y3 == pytest.approx(table_y3, abs=LENGTH_TOLERANCE)
    assert all(s.joints[0] == pytest.approx(TABLE2_STARRED[0], abs=1e-12) for s in real)


def test_solve_fk_returns_table_1_starred_pose(supervisor, paper):
    """Table 1's joints give its starred pose in assembly mode (+1, +1, -1)."""
    response = solve_fk(supervisor, *TABLE1_JOINTS, all_modes=True)
    assert response.success, response.message
    assert response.y == pytest.approx(TABLE1_STARRED[0], abs=LENGTH_TOLERANCE)
    assert response.z == pytest.approx(TABLE1_STARRED[1], abs=LENGTH_TOLERANCE)
    assert response.beta == pytest.approx(TABLE1_STARRED[2], abs=ANGLE_TOLERANCE)
    own = kinematics.solve_forward(paper, kinematics.Joints(*TABLE1_JOINTS))
    assert (response.y, response.z, response.beta) == pytest.approx(
        (own.y, own.z, own.beta), abs=1e-9)
    mode = response.assembly_mode
    assert (mode.m, mode.n, mode.q) == (1, 1, -1)
    real = sorted((s.z, s.beta) for s in response.solutions if s.real)
    assert len(response.solutions) == 8 and len(real) == 4
    for (z, beta), (table_z, table_beta) in zip(real, sorted(TABLE1_REAL)):
        assert z == pytest.approx(table_z, abs=LENGTH_TOLERANCE)
        assert beta == pytest.approx(table_beta, abs=ANGLE_TOLERANCE)


@pytest.mark.parametrize('request_values, reason', [
    ((float('nan'), 0.42872, 0.3045), 'finite'),
    ((0.0, float('inf'), 0.0), 'finite'),
    ((-0.08459, 5.0, 0.3045), 'Eq.'),
])
def test_bad_ik_requests_answer_with_a_reason(supervisor, request_values, reason):
    """Non-finite and unreachable poses: success false, the reason named, the node alive."""
    response = solve_ik(supervisor, *request_values)
    assert not response.success
    assert reason in response.message
    assert solve_ik(supervisor, *TABLE2_POSE).success


def test_singular_request_is_refused_naming_the_singularity(supervisor, paper):
    """A pose with E level with B2 (z = l1, in the configured modes at beta = 0.5): refused."""
    response = solve_ik(supervisor, 0.0, paper.l1 + 0.001, 0.5)
    assert not response.success
    assert 'parallel_leg2' in response.message or 'knee' in response.message
    assert response.margins.level == 'reject'


def test_unreachable_fk_request_answers_with_a_reason(supervisor):
    """Joints that cannot close chain B: success false with the equation."""
    response = solve_fk(supervisor, -0.24459, 0.8, -0.25226)
    assert not response.success and 'Eq.' in response.message
    assert math.isnan(response.y)


def test_the_interface_names_exist(supervisor):
    """The driver's services, action and topics are there under /ppm."""
    services = {name for name, _ in supervisor.node.get_service_names_and_types()}
    topics = {name for name, _ in supervisor.node.get_topic_names_and_types()}
    assert set(ISSUE_NAMES['services']) <= services, set(ISSUE_NAMES['services']) - services
    assert set(ISSUE_NAMES['topics']) <= topics, set(ISSUE_NAMES['topics']) - topics


def test_bad_parameter_is_refused_at_start(start_node_process):
    """A node started with an out-of-range parameter exits 1 naming it; a typo in a file too."""
    process = start_node_process('state_publisher_node', '--ros-args', '-p',
                                 'rates.state_hz:=0.0')
    assert process.process.wait(60) == 1
    assert "'rates.state_hz'" in process.log()
    process = start_node_process('kinematics_node', '--ros-args', '-p',
                                 'geometry:=no_such_geometry')
    assert process.process.wait(60) == 1
    assert 'no_such_geometry' in process.log()


def test_a_pose_of_another_assembly_branch_is_refused_naming_it(supervisor, paper):
    """The IK joints of (0, 0, 0) put the platform elsewhere: success false, the mode named.

    The paper_example's working mode gives joints for this pose, but its assembly mode maps
    them to z = 0.2 m, beta = 0.6975 rad: the pose needs assembly mode (m=-1, n=-1, q=-1).
    """
    response = solve_ik(supervisor, 0.0, 0.0, 0.0)
    assert not response.success
    assert 'assembly mode (m=-1, n=-1, q=-1)' in response.message
    assert all(math.isnan(value) for value in response.joints)
    assert response.margins.level == 'undefined' and math.isnan(response.margins.stroke)


def test_an_answered_pose_round_trips_through_solve_fk(supervisor):
    """What solve_ik answers, solve_fk maps back onto the requested pose."""
    response = solve_ik(supervisor, *TABLE2_POSE)
    assert response.success
    pose = solve_fk(supervisor, *response.joints)
    assert pose.success
    assert (pose.y, pose.z, pose.beta) == pytest.approx(TABLE2_POSE, abs=1e-9)
