"""The driver process stays in charge (issue 9): one per namespace, clean stops, faults on /rosout.

* A second bringup for a namespace that is already served refuses to start, naming the node,
  and the first keeps serving.
* Every way of stopping ends with the drives disabled and the bus released, exit status 0 and
  no crash on stderr: SIGINT, SIGTERM and two SIGINTs 5 ms apart (an impatient Ctrl-C, GNU
  timeout's second signal), 20 times in a row for bringup; the standalone nodes through
  ``ros2 run``, their console script and ``python -m``.
* A fault of the servo layer reaches ``/rosout`` (the library's logging bridged into rclpy).
"""

import re
import signal
import sys
import threading
import time

import pytest
from support.processes import crash_lines, node_command

from .conftest import ROS2, ros2, VENV_BIN, wait_for_nodes

#: Bringup stops, in this order, repeated up to STOPS.
STOP_KINDS = ('SIGINT', 'SIGTERM', 'double SIGINT')
STOPS = 20
#: Pause between the two signals of a double Ctrl-C [s].
DOUBLE_SIGNAL_GAP = 0.005


def stop(process, kind: str) -> int:
    """Stop ``process`` the ``kind`` way; return its exit status."""
    if kind == 'SIGTERM':
        process.send_signal(signal.SIGTERM)
    else:
        process.send_signal(signal.SIGINT)
        if kind == 'double SIGINT':
            time.sleep(DOUBLE_SIGNAL_GAP)
            process.send_signal(signal.SIGINT)
    return process.stop()


def test_a_second_bringup_in_the_same_namespace_refuses_to_start(start_bringup, start_process):
    """The second exits 1 naming the node that already runs; the first still serves."""
    first = start_bringup('--no-demo-cycle', namespace='dup')
    second = start_process(node_command('bringup', '--sim', '--no-demo-cycle', '--namespace',
                                        'dup'))
    assert second.wait(60.0) == 1, second.log()[-3000:]
    errors = [line for line in second.stderr().splitlines() if line.startswith('error:')]
    assert errors and '/dup/' in errors[0] and 'already running' in errors[0], second.stderr()
    assert 'drives enabled' not in second.log()
    assert first.running()
    assert ros2('ros2 lifecycle get /dup/servo_interface').stdout.startswith('active')
    assert stop(first, 'SIGINT') == 0


def test_bringup_stops_cleanly_every_time(start_process):
    """SIGINT, SIGTERM, a double SIGINT, in turn: drives released, exit 0, stderr clean."""
    for index in range(STOPS):
        kind = STOP_KINDS[index % len(STOP_KINDS)]
        process = start_process(node_command('bringup', '--sim', '--no-demo-cycle',
                                             '--namespace', f'stop{index}'),
                                ready='bringup ready')
        code = stop(process, kind)
        assert code == 0, f'stop {index} ({kind}): exit {code}\n{process.stderr()[-3000:]}'
        assert 'drives disabled, bus released' in process.log(), f'stop {index} ({kind})'
        assert crash_lines(process.stderr()) == [], f'stop {index} ({kind})'


@pytest.mark.parametrize('launcher', ['ros2 run', 'console script', 'python -m'])
@pytest.mark.parametrize('name, module', [('kinematics', 'kinematics_node'),
                                          ('state_publisher', 'state_publisher_node')])
def test_standalone_nodes_stop_cleanly(start_process, launcher, name, module):
    """The kinematics and state_publisher nodes: SIGINT ends them with 0, stderr clean."""
    command = {'ros2 run': [str(ROS2), 'run', 'ppm_driver', name],
               'console script': [str(VENV_BIN / name)],
               'python -m': [sys.executable, '-m', f'ppm_driver.nodes.{module}']}[launcher]
    process = start_process(command + ['--ros-args', '-r', f'__ns:=/solo_{name}'])
    wait_for_nodes([f'/solo_{name}/{name}'])
    code = stop(process, 'SIGINT')
    assert code == 0, f'{launcher} {name}: exit {code}\n{process.stderr()[-3000:]}'
    assert crash_lines(process.stderr()) == []


def test_an_injected_fault_reaches_rosout(start_bringup):
    """The servo layer's fault line is on /rosout under servo_interface's logger."""
    cell = start_bringup('--no-demo-cycle', namespace='logs')
    echo = {}

    def listen() -> None:
        echo['result'] = ros2('ros2 topic echo /rosout rcl_interfaces/msg/Log',
                              interrupt_after=25.0)

    listener = threading.Thread(target=listen)
    listener.start()
    time.sleep(5.0)   # the echo process starts and subscribes
    injected = ros2('ros2 service call /logs/sim/inject_fault ppm_interfaces/srv/InjectFault '
                    '"{node_id: 2, kind: emcy_fault}"')
    assert 'success=True' in injected.stdout, injected.stdout
    listener.join(60.0)
    output = echo['result'].stdout
    assert re.search(r"name: logs\.servo_interface\.servo\n", output), output[-3000:]
    assert re.search(r"msg: '?fault: y2 \(node 2\)", output), output[-3000:]
    assert re.search(r'level: 40', output)   # ERROR
    assert stop(cell, 'SIGINT') == 0
