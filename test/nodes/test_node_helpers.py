"""In-process tests of the node helpers: parameters, parameter files, message conversions."""

import math
import pathlib
from types import SimpleNamespace

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.parameter import Parameter

from ppm_driver import kinematics
from ppm_driver.cell.hub import DriveHub
from ppm_driver.nodes import bringup
from ppm_driver.nodes.convert import quaternion_about_y
from ppm_driver.nodes.errors import ParameterError
from ppm_driver.nodes.params.catalog import known_parameter_names
from ppm_driver.nodes.params.spec import (check_overrides, check_parameter_file,
                                          declare_parameters, NODE_OPTIONS, ParamSpec,
                                          parameter_file_names, shipped_parameter_file)
from ppm_driver.nodes.state_publisher_node import drive_diagnosis
from ppm_driver.nodes.topic_drives import drive_states_from_status, drive_states_of
from ppm_driver.servo import FaultCause

RATE = ParamSpec('rates.state_hz', 50.0, 'rate [Hz]', value_range=(1.0, 1000.0))
IDS = ParamSpec('drives.node_ids', [1, 2, 3], 'node IDs', value_range=(1, 127), length=3)
NAME = ParamSpec('kind', 'a', 'a kind', choices=('a', 'b'))
AXES = (('y1', 1), ('y2', 2), ('y3', 3))


@pytest.fixture
def make_node(ros_executor):
    """Return a function creating a node with the package's options and given overrides."""
    made = []

    def make(*overrides: Parameter):
        node = rclpy.create_node(f'helper_test_{len(made)}', parameter_overrides=list(overrides),
                                 **NODE_OPTIONS)
        made.append(node)
        return node

    yield make
    for node in made:
        node.destroy_node()


def test_declared_values_and_descriptors(make_node):
    """Defaults and overrides come back validated; descriptors carry ranges and read-only."""
    node = make_node(Parameter('rates.state_hz', value=20.0))
    values = declare_parameters(node, (RATE, IDS, NAME))
    assert values == {'rates.state_hz': 20.0, 'drives.node_ids': (1, 2, 3), 'kind': 'a'}
    descriptor = node.describe_parameter('rates.state_hz')
    assert descriptor.read_only and 'Hz' in descriptor.description
    assert descriptor.floating_point_range[0].to_value == 1000.0
    assert 'exactly 3 values' in node.describe_parameter('drives.node_ids').additional_constraints


@pytest.mark.parametrize('override, fragment', [
    (Parameter('rates.state_hz', value=5000.0), 'rates.state_hz'),
    (Parameter('rates.state_hz', value=float('nan')), 'rates.state_hz'),
    (Parameter('rates.state_hz', value='fast'), 'rates.state_hz'),
    (Parameter('drives.node_ids', value=[1, 2]), "'drives.node_ids': needs 3 values"),
    (Parameter('drives.node_ids', value=[1, 2, 300]), "'drives.node_ids': 300 outside"),
    (Parameter('kind', value='c'), "'kind': 'c' is not one of a, b"),
])
def test_bad_values_are_refused_naming_the_parameter(make_node, override, fragment):
    """A wrong type, an out-of-range or non-finite value, a wrong length: refused by name."""
    node = make_node(override)
    with pytest.raises(ParameterError, match=fragment.replace('(', r'\(')):
        declare_parameters(node, (RATE, IDS, NAME))


def test_undeclared_overrides_do_not_become_parameters(make_node):
    """Overrides nobody declares stay undeclared (no auto-declaration)."""
    node = make_node(Parameter('not_declared', value=1.0))
    declare_parameters(node, (RATE,))
    assert not node.has_parameter('not_declared')


def test_shipped_parameter_file_sets_only_known_parameters():
    """Every name in config/ppm_driver.yaml is declared by some node of bringup."""
    path = shipped_parameter_file()
    assert path is not None and path.name == 'ppm_driver.yaml'
    names = parameter_file_names(path)
    assert {'geometry', 'drives.node_ids', 'speed_scaling', 'rates.stream_hz'} <= set(names)
    assert not any(name.startswith('limits.') for name in names)
    check_parameter_file(path, known_parameter_names(), ('named_poses.',))


def test_parameter_file_with_a_typo_is_refused(tmp_path: pathlib.Path):
    """A misspelt parameter in a parameter file is refused by name."""
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    rates:\n      stream_rate: 100.0\n')
    with pytest.raises(ParameterError, match="'rates.stream_rate'"):
        check_parameter_file(path, known_parameter_names(), ('named_poses.',))
    path.write_text('just text\n')
    with pytest.raises(ParameterError, match='mapping'):
        parameter_file_names(path)


def test_quaternion_is_a_rotation_about_y():
    """Beta maps to (0, sin(beta/2), 0, cos(beta/2)), a unit quaternion."""
    q = quaternion_about_y(0.6)
    assert (q.x, q.z) == (0.0, 0.0)
    assert q.y == pytest.approx(math.sin(0.3)) and q.w == pytest.approx(math.cos(0.3))


def _axis(name, node_id, state='OPERATION ENABLED', fault=None, position=0.1, cause=None,
          heartbeat_ok=True, warning=None):
    return SimpleNamespace(name=name, node_id=node_id, state=state, fault=fault,
                           last_emcy=None, heartbeat_ok=heartbeat_ok, position=position,
                           velocity=0.0, enabled=state == 'OPERATION ENABLED',
                           fault_cause=cause, warning=warning)


def test_drive_states_mark_the_faulted_drive():
    """Only the faulted drive is marked; a latched fault means not enabled for motion."""
    status = SimpleNamespace(axes=(_axis('y1', 1), _axis('y2', 2, 'FAULT', 'EMCY 0x2310'),
                                   _axis('y3', 3, position=None)),
                             faulted=True, faults=('y2: EMCY 0x2310',), bus_ok=True)
    message = drive_states_from_status(status)
    assert [d.fault for d in message.drives] == [False, True, False]
    assert message.drives[1].fault_message == 'EMCY 0x2310'
    assert math.isnan(message.drives[2].position)
    assert not message.enabled and list(message.faults) == ['y2: EMCY 0x2310']
    healthy = SimpleNamespace(axes=(_axis('y1', 1), _axis('y2', 2), _axis('y3', 3)),
                              faulted=False, faults=(), bus_ok=True)
    assert drive_states_from_status(healthy).enabled


def test_the_hub_snapshot_is_enabled_only_while_motion_is_allowed():
    """In-process: no system, no snapshot; enabled drives count only while servo is active."""
    hub = DriveHub()
    assert drive_states_of(hub) is None
    healthy = SimpleNamespace(axes=(_axis('y1', 1), _axis('y2', 2), _axis('y3', 3)),
                              faulted=False, faults=(), bus_ok=True)
    hub.attach(SimpleNamespace(status=lambda: healthy, add_fault_listener=lambda listener: None))
    assert len(drive_states_of(hub).drives) == 3 and not drive_states_of(hub).enabled
    hub.set_motion_allowed(True)
    assert drive_states_of(hub).enabled


def test_overrides_nobody_declares_are_refused(make_node):
    """A typo in a parameter file or a -p is refused, naming it; known names pass."""
    node = make_node(Parameter('rates.state_hz', value=20.0),
                     Parameter('named_poses.pik', value=[0.0, 0.6, 0.0]))
    declare_parameters(node, (RATE,))
    with pytest.raises(ParameterError, match="'named_poses.pik'"):
        check_overrides([node], known_parameter_names(kinematics.load_geometry('sorting_cell')))
    check_overrides([node], known_parameter_names(), ('named_poses.',))
    typo = make_node(Parameter('rates.state_hzz', value=20.0))
    with pytest.raises(ParameterError, match="'rates.state_hzz'"):
        check_overrides([typo], known_parameter_names(), ('named_poses.',))


@pytest.mark.parametrize('axes, bus_ok, levels', [
    # A latched bus-off concerns every drive: ERROR on each, even once the bus is back.
    ([_axis(n, i, 'SWITCH ON DISABLED', cause=FaultCause.BUS_OFF) for n, i in AXES], True,
     [DiagnosticStatus.ERROR] * 3),
    # One drive's heartbeat lost: ERROR there, the others WARN (stopped by it).
    ([_axis('y1', 1, 'SWITCH ON DISABLED', cause=FaultCause.STOPPED),
      _axis('y2', 2, 'SWITCH ON DISABLED', cause=FaultCause.HEARTBEAT_LOST,
            heartbeat_ok=False),
      _axis('y3', 3, 'SWITCH ON DISABLED', cause=FaultCause.STOPPED)], True,
     [DiagnosticStatus.WARN, DiagnosticStatus.ERROR, DiagnosticStatus.WARN]),
    # A warning EMCY only: WARN on that drive, nothing latched.
    ([_axis('y1', 1), _axis('y2', 2, warning='EMCY 0x8120'), _axis('y3', 3)], True,
     [DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.OK]),
    # The bus down: ERROR everywhere.
    ([_axis(n, i) for n, i in AXES], False, [DiagnosticStatus.ERROR] * 3),
])
def test_diagnostics_levels_follow_the_fault_causes(axes, bus_ok, levels):
    """ERROR for a drive's own or the bus's fault, WARN for stopped or warned, else OK."""
    faults = tuple(f'{a.name}: {a.fault_cause.value}' for a in axes
                   if a.fault_cause not in (None, FaultCause.STOPPED))
    status = SimpleNamespace(axes=tuple(axes), faulted=bool(faults), faults=faults,
                             bus_ok=bus_ok)
    message = drive_states_from_status(status)
    assert [drive_diagnosis(d, message)[0] for d in message.drives] == levels


@pytest.mark.parametrize('flags, demo', [
    (['--sim'], True), (['--sim', '--no-demo-cycle'], False), (['--autostart'], False),
    ([], False), (['--autostart', '--demo-cycle'], True)])
def test_the_demo_cycle_runs_only_in_simulation_or_when_asked(flags, demo):
    """A real cell (no --sim) never moves by itself: the demo needs --demo-cycle there."""
    assert bringup.parse_arguments(flags).demo_cycle is demo
