"""Helpers of the packaging tests: the real ``ros2`` command, its environment, tools/dev.py.

Every process started here gets loopback-only DDS discovery and the run's ROS_DOMAIN_ID
(test/conftest.py sets both; :func:`support.processes.require_local_ros_environment` refuses to
go on without them).
"""

import importlib.util
import os
import pathlib
import subprocess
import sys
import types
from typing import Dict, Optional, Sequence

import pytest
from support.processes import require_local_ros_environment

REPO = pathlib.Path(__file__).resolve().parents[2]
VENV_BIN = pathlib.Path(sys.executable).parent
ROS2 = VENV_BIN / 'ros2'
#: Longest wait for one command [s].
COMMAND_TIMEOUT = 120.0


def require_ros2() -> None:
    """Skip the calling test unless the real ros2 command line is installed in the venv."""
    if not ROS2.is_file():
        pytest.skip('the ros2 command line is not installed in the venv: `tools/dev setup` '
                    'installs it from ../shared/wheels/ros2cli-jazzy when that folder exists')


def ros_environment(ament_prefix_path: str = sys.prefix) -> Dict[str, str]:
    """Return the environment of the venv's ROS 2 (as /opt/ros/jazzy/setup.bash would set it)."""
    environment = require_local_ros_environment()
    for name in ('PYTHONPATH', 'CMAKE_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'VIRTUAL_ENV'):
        environment.pop(name, None)
    environment.update(AMENT_PREFIX_PATH=ament_prefix_path, ROS_DISTRO='jazzy',
                       ROS_VERSION='2', ROS_PYTHON_VERSION='3')
    environment['PATH'] = os.pathsep.join([str(VENV_BIN), environment.get('PATH', '')])
    return environment


def run(command: Sequence[str], env: Dict[str, str], timeout: float = COMMAND_TIMEOUT,
        cwd: Optional[pathlib.Path] = None) -> subprocess.CompletedProcess:
    """Run ``command`` to its end; stdout and stderr apart. A timeout fails the test."""
    try:
        return subprocess.run([str(part) for part in command], env=env, cwd=cwd or REPO,
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as error:
        raise AssertionError(f'{" ".join(map(str, command))} did not finish in {timeout} s:\n'
                             f'{error.stdout}\n{error.stderr}') from None


def dev_tool() -> types.ModuleType:
    """Return tools/dev.py as a module (its commands and the package's console scripts)."""
    spec = importlib.util.spec_from_file_location('ppm_tools_dev', REPO / 'tools' / 'dev.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
