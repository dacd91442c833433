"""The generated ppm_interfaces types: fields, constants, defaults and a DDS round trip.

The modules are the ones `tools/dev setup` builds with cmake into the venv.
"""

import dataclasses
import importlib
import math
import pathlib
import re
import threading
from typing import Dict

import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.serialization import deserialize_message, serialize_message

from ppm_interfaces.action import MoveTo
from ppm_interfaces.msg import (AssemblyMode, AssemblyModeSolution, DriveState, PlatformState,
                                SingularityMargins, WorkingMode, WorkingModeSolution)
from ppm_interfaces.srv import SolveFK, SolveIK

INTERFACES_DIR = pathlib.Path(__file__).resolve().parent.parent / 'ppm_interfaces'
MARGIN_FIELDS = ('serial_leg2', 'serial_leg3', 'serial_c3f', 'parallel_leg2',
                 'parallel_theta', 'knee', 'stroke', 'parallel_leg3')
ROUND_TRIP_TIMEOUT = 10.0  # [s] for discovery and one service call

EXPECTED_FIELDS: Dict[type, Dict[str, str]] = {
    AssemblyMode: {'m': 'int8', 'n': 'int8', 'q': 'int8'},
    WorkingMode: {'u': 'int8', 'w': 'int8', 'v': 'int8'},
    SingularityMargins: dict({name: 'double' for name in MARGIN_FIELDS},
                             nearest='string', level='string'),
    WorkingModeSolution: {'mode': 'ppm_interfaces/WorkingMode', 'real': 'boolean',
                          'joints': 'double[3]'},
    AssemblyModeSolution: {'mode': 'ppm_interfaces/AssemblyMode', 'real': 'boolean',
                           'y': 'double', 'z': 'double', 'beta': 'double'},
    DriveState: {'name': 'string', 'node_id': 'uint8', 'state': 'string', 'fault': 'boolean',
                 'fault_cause': 'string', 'warning': 'string', 'fault_message': 'string',
                 'heartbeat_ok': 'boolean', 'position': 'double', 'velocity': 'double'},
    PlatformState: {'header': 'std_msgs/Header', 'y': 'double', 'z': 'double',
                    'beta': 'double', 'joints': 'double[3]', 'joint_velocities': 'double[3]',
                    'assembly_mode': 'ppm_interfaces/AssemblyMode',
                    'working_mode': 'ppm_interfaces/WorkingMode',
                    'margins': 'ppm_interfaces/SingularityMargins',
                    'drives': 'sequence<ppm_interfaces/DriveState>'},
    SolveIK.Request: {'y': 'double', 'z': 'double', 'beta': 'double', 'all_modes': 'boolean'},
    SolveIK.Response: {'success': 'boolean', 'message': 'string', 'joints': 'double[3]',
                       'working_mode': 'ppm_interfaces/WorkingMode',
                       'margins': 'ppm_interfaces/SingularityMargins',
                       'solutions': 'sequence<ppm_interfaces/WorkingModeSolution>'},
    SolveFK.Request: {'y1': 'double', 'y2': 'double', 'y3': 'double', 'all_modes': 'boolean'},
    SolveFK.Response: {'success': 'boolean', 'message': 'string', 'y': 'double', 'z': 'double',
                       'beta': 'double', 'assembly_mode': 'ppm_interfaces/AssemblyMode',
                       'margins': 'ppm_interfaces/SingularityMargins',
                       'solutions': 'sequence<ppm_interfaces/AssemblyModeSolution>'},
    MoveTo.Goal: {'named_pose': 'string', 'target_type': 'uint8', 'y': 'double',
                  'z': 'double', 'beta': 'double', 'joints': 'double[3]', 'space': 'uint8',
                  'velocity_scaling': 'double'},
    MoveTo.Result: {'error_code': 'int32', 'error_string': 'string', 'duration': 'double',
                    'final_joints': 'double[3]'},
    MoveTo.Feedback: {'progress': 'double', 'time_remaining': 'double', 'y': 'double',
                      'z': 'double', 'beta': 'double', 'joints': 'double[3]'},
}


def test_every_interface_file_is_generated_and_importable() -> None:
    """Each msg/srv/action file is listed in CMakeLists.txt and its Python type imports."""
    files = sorted(str(path.relative_to(INTERFACES_DIR)) for kind in ('msg', 'srv', 'action')
                   for path in (INTERFACES_DIR / kind).glob(f'*.{kind}'))
    listed = sorted(re.findall(r'"((?:msg|srv|action)/\w+\.(?:msg|srv|action))"',
                               (INTERFACES_DIR / 'CMakeLists.txt').read_text()))
    assert files == listed
    for name in files:
        kind, type_name = name.split('.')[0].split('/')
        module = importlib.import_module(f'ppm_interfaces.{kind}')
        assert hasattr(module, type_name), f'{name} not generated; run tools/dev setup'
    assert 'msg/PlatformState.msg' in files and 'action/MoveTo.action' in files


@pytest.mark.parametrize('message_type', list(EXPECTED_FIELDS), ids=lambda t: t.__qualname__)
def test_fields_and_types(message_type: type) -> None:
    """Each type has exactly the agreed fields, in order, with the agreed types."""
    assert message_type.get_fields_and_field_types() == EXPECTED_FIELDS[message_type]
    assert list(message_type.get_fields_and_field_types()) == list(
        EXPECTED_FIELDS[message_type])


@pytest.mark.parametrize('message_type', list(EXPECTED_FIELDS), ids=lambda t: t.__qualname__)
def test_default_values(message_type: type) -> None:
    """Defaults are zero, empty or false; fixed arrays have three zeros."""
    message = message_type()
    for name, field_type in EXPECTED_FIELDS[message_type].items():
        value = getattr(message, name)
        if field_type == 'double[3]':
            assert len(value) == 3 and not any(value)
        elif field_type.startswith('sequence<'):
            assert len(value) == 0
        elif field_type in ('double', 'int8', 'uint8', 'int32', 'boolean', 'string'):
            assert not value, f'{message_type.__qualname__}.{name} = {value!r}'
        else:
            assert type(value).__name__ == field_type.split('/')[-1]


def test_move_to_constants() -> None:
    """The MoveTo goal selectors and result codes have the agreed values."""
    assert (MoveTo.Goal.TARGET_POSE, MoveTo.Goal.TARGET_JOINTS) == (0, 1)
    assert (MoveTo.Goal.SPACE_JOINT, MoveTo.Goal.SPACE_CARTESIAN) == (0, 1)
    codes = {'SUCCESSFUL': 0, 'INVALID_GOAL': -1, 'REJECTED': -2, 'TRIPPED': -3,
             'DRIVE_FAULT': -4, 'CANCELED': -5, 'PREEMPTED': -6, 'NOT_READY': -7,
             'STOPPED': -8, 'SETPOINT_REFUSED': -9}
    assert {name: getattr(MoveTo.Result, name) for name in codes} == codes
    assert MoveTo.Goal().target_type == MoveTo.Goal.TARGET_POSE
    assert MoveTo.Goal().space == MoveTo.Goal.SPACE_JOINT


def test_fixed_arrays_and_integer_ranges_are_enforced_when_checked() -> None:
    """With field checks on, a joint vector of the wrong length and out-of-range ints fail.

    Jazzy checks fields only with check_fields=True or ROS_PYTHON_CHECK_FIELDS=1: nodes must
    validate what they receive themselves.
    """
    with pytest.raises(AssertionError, match='length 3'):
        SolveIK.Response(check_fields=True, joints=[0.1, 0.2])
    with pytest.raises(AssertionError):
        AssemblyMode(check_fields=True, m=200)
    with pytest.raises(AssertionError):
        DriveState(check_fields=True, node_id=-1)
    checked = WorkingModeSolution(check_fields=True, joints=[0.1, 0.2, 0.3])
    assert list(checked.joints) == [0.1, 0.2, 0.3]


def test_margin_fields_mirror_the_kinematics_dataclass() -> None:
    """SingularityMargins.msg has the float fields of kinematics.SingularityMargins, in order."""
    kinematics = pytest.importorskip('ppm_driver.kinematics',
                                     reason='kinematics layer not written yet')
    names = tuple(field.name for field in dataclasses.fields(kinematics.SingularityMargins))
    assert names == MARGIN_FIELDS


def sample_platform_state() -> PlatformState:
    """Return a PlatformState with every nested field set to something non-default."""
    state = PlatformState(y=-0.08459, z=0.42872, beta=0.3045, joints=[0.1, -0.2, 0.3],
                          joint_velocities=[0.01, 0.0, -0.01])
    state.header.frame_id = 'base'
    state.header.stamp.sec = 12
    state.assembly_mode = AssemblyMode(m=1, n=1, q=-1)
    state.working_mode = WorkingMode(u=1, w=-1, v=-1)
    state.margins = SingularityMargins(parallel_theta=0.7, stroke=0.05, nearest='stroke',
                                       level='warn')
    state.drives = [DriveState(name=f'axis{i}', node_id=i, state='OPERATION ENABLED',
                               heartbeat_ok=True, position=0.1 * i) for i in (1, 2, 3)]
    return state


def test_serialization_round_trip() -> None:
    """Nested messages survive CDR serialisation through the generated type support."""
    state = sample_platform_state()
    copy = deserialize_message(serialize_message(state), PlatformState)
    assert copy == state
    assert [drive.name for drive in copy.drives] == ['axis1', 'axis2', 'axis3']
    goal = MoveTo.Goal(named_pose='home', target_type=MoveTo.Goal.TARGET_JOINTS,
                       joints=[0.1, 0.2, 0.3], velocity_scaling=0.5)
    assert deserialize_message(serialize_message(goal), MoveTo.Goal) == goal


def solve_ik_stand_in(request: SolveIK.Request, response: SolveIK.Response) -> SolveIK.Response:
    """Answer SolveIK with values computed from the request, so the test can check them."""
    response.success = request.z > 0.0
    response.message = '' if response.success else 'z must be positive'
    response.joints = [request.y, request.z, request.beta]
    response.working_mode = WorkingMode(u=1, w=-1, v=-1)
    response.margins = SingularityMargins(knee=request.z, nearest='knee', level='ok')
    if request.all_modes:
        response.solutions = [
            WorkingModeSolution(mode=WorkingMode(u=u, w=w, v=v), real=u > 0,
                                joints=[request.y * u, request.z * w, request.beta * v]
                                if u > 0 else [math.nan] * 3)
            for u in (1, -1) for w in (1, -1) for v in (1, -1)]
    return response


@pytest.fixture
def ros_context():
    """Yield an rclpy context of this test alone (DDS on loopback, see conftest.py)."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def test_solve_ik_service_round_trip(ros_context) -> None:
    """A SolveIK request and its response cross DDS between two nodes."""
    server = rclpy.create_node('solve_ik_test_server', context=ros_context)
    client_node = rclpy.create_node('solve_ik_test_client', context=ros_context)
    server.create_service(SolveIK, 'solve_ik_round_trip', solve_ik_stand_in)
    client = client_node.create_client(SolveIK, 'solve_ik_round_trip')
    executor = MultiThreadedExecutor(context=ros_context)
    executor.add_node(server)
    executor.add_node(client_node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert client.wait_for_service(timeout_sec=ROUND_TRIP_TIMEOUT)
        done = threading.Event()
        future = client.call_async(SolveIK.Request(y=-0.08459, z=0.42872, beta=0.3045,
                                                   all_modes=True))
        future.add_done_callback(lambda _: done.set())
        assert done.wait(ROUND_TRIP_TIMEOUT), 'no SolveIK response'
        response = future.result()
    finally:
        executor.shutdown()
        spinner.join(ROUND_TRIP_TIMEOUT)
        server.destroy_node()
        client_node.destroy_node()
    assert response.success and response.message == ''
    assert list(response.joints) == [-0.08459, 0.42872, 0.3045]
    assert (response.working_mode.u, response.working_mode.w, response.working_mode.v) == (
        1, -1, -1)
    assert response.margins.knee == 0.42872 and response.margins.level == 'ok'
    assert len(response.solutions) == 8
    modes = {(s.mode.u, s.mode.w, s.mode.v) for s in response.solutions}
    assert len(modes) == 8
    for solution in response.solutions:
        assert solution.real == (solution.mode.u > 0)
        assert all(math.isnan(j) for j in solution.joints) != solution.real
