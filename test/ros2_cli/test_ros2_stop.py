"""A quick stop is served at once, whatever else servo_interface is doing (issue 9, item 3).

servo_interface runs on its own with simulated drives whose homing is slow (method 17, the
negative limit switch, at 5 mm/s, so a homing takes much longer than the test) and, for the
enable case, a fake drive that refuses transition 4 (enable timeout 20 s). ``home`` and
``enable`` are called with ``ros2 service call`` in the background; ``stop`` is called while
they run and must be answered before them: the node's log shows the operation started, then
the quick stop, and the operation is refused because the quick stop interrupted it (its refusal
and the stop's log line come from two threads, in either order). No duration is asserted.
"""

import re
import subprocess
import threading
import time

import pytest
import yaml

from .conftest import ROS2, ros2, wait_for_nodes

NAMESPACE = '/st'
NODE = f'{NAMESPACE}/servo_interface'
#: Homing speed of the slow homing [m/s] and how long the test lets it run before stopping [s].
HOMING_SPEED = 0.005
RUN_BEFORE_STOP = 1.5


class Background:
    """A ros2 command running in a thread."""

    def __init__(self, command: str) -> None:
        self.command = command
        self.result = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        self.result = ros2(self.command)

    def join(self, timeout: float = 60.0) -> subprocess.CompletedProcess:
        """Wait for the answer; return it."""
        self._thread.join(timeout)
        assert self.result is not None, f'{self.command!r} did not answer'
        return self.result


@pytest.fixture(scope='module')
def slow_homing_config(tmp_path_factory):
    """Write servo_sim with a slow homing towards the negative limit switch."""
    from ppm_driver.config_paths import find_config
    data = yaml.safe_load(find_config('servo_sim.yaml').read_text())
    data['eds'] = str(find_config(data['eds']))
    data['timeouts'].update(homing=60.0, enable=20.0)   # both far longer than the test
    for axis in data['axes']:
        axis.update(homing_method=17, homing_speed=HOMING_SPEED)
    path = tmp_path_factory.mktemp('stop') / 'servo_slow_homing.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope='module')
def node(start_process, slow_homing_config):
    """servo_interface on its own, simulated, slow homing; configured (inactive)."""
    process = start_process([str(ROS2), 'run', 'ppm_driver', 'servo_interface', '--ros-args',
                             '-r', f'__ns:={NAMESPACE}', '-p', 'sim.enabled:=true',
                             '-p', f'servo_config:={slow_homing_config}'],
                            ready='drives y1=node 1')
    wait_for_nodes([NODE])
    assert 'Transitioning successful' in ros2(f'ros2 lifecycle set {NODE} configure').stdout
    return process


def wait_for_new_log(node, text: str, timeout: float = 60.0) -> None:
    """Wait until ``text`` appears in the node's output after the lines seen so far."""
    seen = len(node.log())
    deadline = time.monotonic() + timeout
    while text not in node.log()[seen:]:
        assert time.monotonic() < deadline, f'{text!r} not logged within {timeout} s'
        time.sleep(0.05)


def assert_logged_in_order(node, *texts: str) -> None:
    """Assert that the node's latest lines with ``texts`` were logged in this order."""
    lines = node.log().splitlines()
    last = [max(i for i, line in enumerate(lines) if text in line) for text in texts]
    assert last == sorted(last), f'logged out of order: {list(zip(texts, last))}'


def trigger(name: str) -> str:
    """Call a Trigger service of the node; return what ros2 printed."""
    return ros2(f'ros2 service call {NAMESPACE}/{name} std_srvs/srv/Trigger').stdout


def lifecycle_state() -> str:
    """Return the node's lifecycle state label."""
    return ros2(f'ros2 lifecycle get {NODE}').stdout.split()[0]


def test_stop_during_homing_is_answered_first_and_ends_the_homing(node):
    """The home service runs; stop answers while it does; homing then fails: interrupted."""
    assert lifecycle_state() == 'inactive'
    home = Background(f'ros2 service call {NAMESPACE}/home std_srvs/srv/Trigger')
    wait_for_new_log(node, 'homing started')
    time.sleep(RUN_BEFORE_STOP)
    assert home.result is None, 'homing finished before the stop: not slow enough to test'
    stop = trigger('stop')
    assert 'success=True' in stop and 'quick stop' in stop
    result = home.join()
    assert 'success=False' in result.stdout, result.stdout
    assert 'interrupted by a quick stop' in result.stdout, result.stdout
    assert_logged_in_order(node, 'homing started', 'quick stop commanded')
    assert_logged_in_order(node, 'homing started', 'home refused')
    assert node.running()
    assert lifecycle_state() == 'inactive'


def test_stop_during_enable_is_answered_first(node):
    """The enable service waits for a drive refusing transition 4; stop answers first."""
    injected = ros2(f'ros2 service call {NAMESPACE}/sim/inject_fault '
                    'ppm_interfaces/srv/InjectFault "{node_id: 2, kind: refuse_enable}"')
    assert 'success=True' in injected.stdout, injected.stdout
    try:
        enable = Background(f'ros2 service call {NAMESPACE}/enable std_srvs/srv/Trigger')
        wait_for_new_log(node, 'enabling the drives')
        time.sleep(RUN_BEFORE_STOP)
        assert enable.result is None, 'enable answered before the stop: nothing to test'
        stop = trigger('stop')
        assert 'success=True' in stop
        result = enable.join()
        assert 'success=False' in result.stdout
        assert 'interrupted by a quick stop' in result.stdout, result.stdout
        assert_logged_in_order(node, 'enabling the drives', 'quick stop commanded')
        assert_logged_in_order(node, 'enabling the drives', 'enable refused')
    finally:
        ros2(f'ros2 service call {NAMESPACE}/sim/inject_fault ppm_interfaces/srv/InjectFault '
             '"{node_id: 2, kind: refuse_enable, clear: true}"')
    assert lifecycle_state() == 'inactive'
    assert re.search(r'success=True', trigger('enable'))
    assert lifecycle_state() == 'active'
