"""The driver as a ROS user drives it: the real ``ros2`` command line against ``bringup --sim``.

``ros2`` is ros2cli 0.32.2 (jazzy), installed into the venv by ``tools/dev setup`` from
``../shared/wheels/ros2cli-jazzy`` where that folder exists; without it (a user's clone) every
test here skips with that reason. The commands run with this run's ROS environment
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID from test/conftest.py, the venv as
AMENT_PREFIX_PATH). One ros2 daemon serves the session, started with these variables and
stopped at its end.
"""

import os
import pathlib
import shlex
import signal
import subprocess
import sys
import time
from typing import Callable, List, Optional, Sequence

import pytest
from support.processes import node_command, NodeProcess, require_local_ros_environment

VENV_BIN = pathlib.Path(sys.executable).parent
ROS2 = VENV_BIN / 'ros2'
#: Longest wait for a bringup to say it is ready [s].
STARTUP_TIMEOUT = 60.0
#: Longest wait for bringup's demo (twelve moves) to end [s]: a loaded CI machine took 70 s.
DEMO_TIMEOUT = 240.0
#: Longest wait for one ros2 command [s].
COMMAND_TIMEOUT = 60.0
#: Longest wait for the daemon to list a process's nodes [s].
DISCOVERY_TIMEOUT = 30.0
#: Namespace of the README's commands.
NAMESPACE = 'ppm'


def ros2_environment() -> dict:
    """Return the environment of a ros2 command: the run's ROS_* plus the venv's ament prefix."""
    environment = require_local_ros_environment()
    environment.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    environment.update(ROS_DISTRO='jazzy', ROS_VERSION='2', ROS_PYTHON_VERSION='3')
    environment['PATH'] = os.pathsep.join([str(VENV_BIN), environment.get('PATH', '')])
    return environment


def ros2(command: str, timeout: float = COMMAND_TIMEOUT,
         interrupt_after: Optional[float] = None) -> subprocess.CompletedProcess:
    """Run one ``ros2 ...`` command line (as a shell would split it); return its outcome.

    ``interrupt_after`` [s]: a command that runs until stopped (``topic hz``) gets SIGINT then,
    like a user's Ctrl-C; its output so far is returned.
    """
    args = shlex.split(command)
    if args[0] != 'ros2':
        raise ValueError(f'not a ros2 command: {command!r}')
    process = subprocess.Popen([str(ROS2), *args[1:]], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=ros2_environment(),
                               start_new_session=True)
    try:
        out, err = process.communicate(timeout=interrupt_after or timeout)
    except subprocess.TimeoutExpired:
        if interrupt_after is None:
            process.kill()
            out, err = process.communicate()
            raise AssertionError(f'{command!r} did not finish in {timeout} s:\n{out}\n{err}')
        process.send_signal(signal.SIGINT)
        try:
            out, err = process.communicate(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            out, err = process.communicate()
    return subprocess.CompletedProcess(args, process.returncode, out, err)


@pytest.fixture(scope='session', autouse=True)
def ros2_daemon():
    """Skip without ros2; start the daemon with this run's variables, stop it at the end."""
    if not ROS2.is_file():
        pytest.skip('the ros2 command line is not installed in the venv: `tools/dev setup` '
                    'installs it from ../shared/wheels/ros2cli-jazzy when that folder exists')
    started = ros2('ros2 daemon start')
    assert started.returncode == 0, started.stderr
    yield
    ros2('ros2 daemon stop')


def wait_for_nodes(names: Sequence[str], timeout: float = DISCOVERY_TIMEOUT) -> None:
    """Wait until ``ros2 node list`` shows every node of ``names``."""
    deadline = time.monotonic() + timeout
    while True:
        listed = ros2('ros2 node list').stdout.split()
        if all(name in listed for name in names):
            return
        if time.monotonic() > deadline:
            raise AssertionError(f'ros2 node list shows {listed}, not all of {list(names)}')
        time.sleep(0.5)


BRINGUP_NODES = ('kinematics', 'servo_interface', 'state_publisher', 'trajectory_streamer')


@pytest.fixture(scope='module')
def start_process(tmp_path_factory) -> Callable[..., NodeProcess]:
    """Return a function starting a driver command; stops what is left after the module."""
    started: List[NodeProcess] = []

    def start(command: Sequence[str], ready: Optional[str] = None,
              timeout: float = STARTUP_TIMEOUT) -> NodeProcess:
        log = tmp_path_factory.mktemp('ros2cli_logs') / f'process_{len(started)}.log'
        process = NodeProcess([str(part) for part in command], log, env=ros2_environment())
        started.append(process)
        if ready is not None and not process.wait_for_log(ready, timeout):
            process.stop()
            pytest.fail(f'{" ".join(command)} did not print {ready!r}:\n{process.log()[-3000:]}')
        return process

    yield start
    for process in started:
        process.stop()


@pytest.fixture(scope='module')
def start_bringup(start_process) -> Callable[..., NodeProcess]:
    """Return a function starting ``bringup --sim ARGS`` and waiting until ros2 sees it."""
    def start(*args: str, namespace: str = NAMESPACE, ready: str = 'bringup ready',
              wait_for_graph: bool = True, timeout: float = STARTUP_TIMEOUT) -> NodeProcess:
        process = start_process(node_command('bringup', '--sim', '--namespace', namespace,
                                             *args), ready=ready, timeout=timeout)
        if wait_for_graph:
            wait_for_nodes([f'/{namespace}/{name}' for name in BRINGUP_NODES])
        return process
    return start
