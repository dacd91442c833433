"""servo_interface's lifecycle via ``ros2``: invalid requests refused, torque follows the state.

The node runs on its own, the way docs/nodes.md shows it: ``ros2 run ppm_driver
servo_interface`` with ``sim.enabled`` and nothing else. Every transition that the current
state does not offer is refused (``success=False``) by the raw ``change_state`` service, by id
and by label, and the node keeps serving; the drive states follow the lifecycle state.
"""

import re

import pytest
from lifecycle_msgs.msg import Transition
from support.processes import crash_lines

from .conftest import ROS2, ros2, wait_for_nodes

NAMESPACE = '/lc'
NODE = f'{NAMESPACE}/servo_interface'
COMMAND = ['ros2', 'run', 'ppm_driver', 'servo_interface', '--ros-args', '-r',
           f'__ns:={NAMESPACE}', '-p', 'sim.enabled:=true']

#: Transition ids by label (lifecycle_msgs/Transition) and the ones each state offers.
TRANSITIONS = {
    'configure': Transition.TRANSITION_CONFIGURE, 'cleanup': Transition.TRANSITION_CLEANUP,
    'activate': Transition.TRANSITION_ACTIVATE, 'deactivate': Transition.TRANSITION_DEACTIVATE,
}
OFFERED = {'unconfigured': {'configure', 'shutdown'},
           'inactive': {'cleanup', 'activate', 'shutdown'},
           'active': {'deactivate', 'shutdown'},
           'finalized': set()}


@pytest.fixture(scope='module')
def node(start_process):
    """Start servo_interface on its own (unconfigured, simulated drives)."""
    process = start_process([str(ROS2), *COMMAND[1:]], ready='drives y1=node 1')
    wait_for_nodes([NODE])
    return process


def state() -> str:
    """Return the label of the node's lifecycle state, as ros2 lifecycle get prints it."""
    result = ros2(f'ros2 lifecycle get {NODE}')
    match = re.match(r'(\w+) \[\d+\]', result.stdout.strip())
    assert match, f'ros2 lifecycle get printed {result.stdout!r} {result.stderr!r}'
    return match.group(1)


def change_state(**transition) -> bool:
    """Call change_state with a transition given by id or label; return its success."""
    fields = ', '.join(f'{key}: {value}' for key, value in transition.items())
    result = ros2(f'ros2 service call {NODE}/change_state lifecycle_msgs/srv/ChangeState '
                  f'"{{transition: {{{fields}}}}}"')
    assert result.returncode == 0, result.stderr
    match = re.search(r'success=(True|False)', result.stdout)
    assert match, result.stdout
    return match.group(1) == 'True'


def trigger(name: str) -> str:
    """Call a std_srvs/Trigger service of the node; return the printed response."""
    result = ros2(f'ros2 service call {NAMESPACE}/{name} std_srvs/srv/Trigger')
    assert result.returncode == 0, result.stderr
    return result.stdout


def drive_states() -> str:
    """Return one servo/drive_states message as ros2 topic echo prints it."""
    result = ros2(f'ros2 topic echo --once {NAMESPACE}/servo/drive_states')
    assert result.returncode == 0, result.stderr
    return result.stdout


def refuse_every_unoffered_transition(current: str) -> None:
    """Every transition ``current`` does not offer is refused, by id and by label."""
    for label, transition_id in TRANSITIONS.items():
        if label in OFFERED[current]:
            continue
        assert not change_state(id=transition_id), f'{label} (id) accepted in {current}'
        assert not change_state(label=label), f'{label} (label) accepted in {current}'
        assert state() == current


def test_unconfigured_refuses_what_it_does_not_offer(node):
    """Started unconfigured: activate, deactivate, cleanup refused; enable says configure."""
    assert state() == 'unconfigured'
    refuse_every_unoffered_transition('unconfigured')
    answer = trigger('enable')
    assert 'success=False' in answer and 'configure' in answer
    assert 'enabled: false' in drive_states()


def test_inactive_means_configured_without_torque(node):
    """configure: inactive, drives SWITCHED ON, not enabled; configure again is refused."""
    assert change_state(label='configure')
    assert state() == 'inactive'
    refuse_every_unoffered_transition('inactive')
    states = drive_states()
    assert states.count("state: SWITCHED ON") == 3 and 'enabled: false' in states


def test_enable_and_disable_are_the_lifecycle_transitions(node):
    """The enable and disable services are the lifecycle transitions: never contradicting."""
    assert 'success=True' in trigger('enable')
    assert state() == 'active'
    states = drive_states()
    assert states.count('state: OPERATION ENABLED') == 3 and 'enabled: true' in states
    refuse_every_unoffered_transition('active')
    assert 'success=True' in trigger('disable')
    assert state() == 'inactive'
    assert drive_states().count('state: SWITCHED ON') == 3


def test_a_quick_stop_while_active_ends_in_inactive(node):
    """stop: every drive loses torque and the lifecycle follows to inactive."""
    assert change_state(label='activate') and state() == 'active'
    assert 'success=True' in trigger('stop')
    for _ in range(20):
        if state() == 'inactive':
            break
    assert state() == 'inactive'
    assert 'OPERATION ENABLED' not in drive_states()


def test_finalized_refuses_everything_and_the_node_stays_up(node):
    """shutdown: finalized; every transition refused; the process still answers."""
    assert change_state(label='shutdown')
    assert state() == 'finalized'
    refuse_every_unoffered_transition('finalized')
    assert not change_state(label='shutdown')
    assert node.running()


def test_the_node_stops_cleanly(node):
    """SIGINT: exit 0, no crash on stderr."""
    assert node.stop() == 0
    assert crash_lines(node.stderr()) == []
