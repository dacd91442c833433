"""``ros2 run ppm_driver <executable>`` from the development venv (``tools/dev setup``).

The editable install leaves no trace in the ament index; tools/dev.py's ``ensure_ament_index``
registers the package in the venv's index, so ``ros2 pkg`` and ``ros2 run`` see it with
AMENT_PREFIX_PATH set to the venv (as ``tools/dev shell`` and ``tools/dev test`` set it).
Skipped without the ros2 command line in the venv.
"""

import pathlib
import re
import sys

from .packaging_helpers import dev_tool, require_ros2, ros_environment, ROS2, run
import pytest

#: Table 2's configuration (mm, rad) and its joints in the configured working mode
#: (u, w, v) = (+1, -1, -1), from the caption's rounded z = 428.72 (docs/paper_findings.md).
TABLE_2_POSE = ('-84.59', '428.72', '0.3045')
TABLE_2_JOINTS_MM = (-244.59, 303.32, -252.2794)
#: Agreement with the printed digits [mm].
TABLE_2_TOLERANCE_MM = 5e-4


@pytest.fixture(autouse=True)
def ros2_installed():
    """Skip without the ros2 command line."""
    require_ros2()


def test_ros2_pkg_sees_the_package_in_the_venv():
    """``ros2 pkg prefix``/``executables``: the venv, and every console script of setup.py."""
    environment = ros_environment()
    prefix = run([ROS2, 'pkg', 'prefix', 'ppm_driver'], environment)
    assert prefix.stdout.strip() == sys.prefix, prefix
    listed = run([ROS2, 'pkg', 'executables', 'ppm_driver'], environment)
    expected = {f'ppm_driver {name}' for name in dev_tool().console_scripts()}
    assert set(listed.stdout.split('\n')) - {''} == expected, listed.stdout


def test_ros2_run_runs_a_console_script_of_the_venv():
    """``ros2 run ppm_driver ppm-kinematics ik`` gives Table 2's joints (configured mode)."""
    y, z, beta = TABLE_2_POSE
    result = run([ROS2, 'run', 'ppm_driver', 'ppm-kinematics', 'ik', '--geometry',
                  'paper_example', '--units', 'mm', '--y', y, '--z', z, '--beta', beta],
                 ros_environment(), cwd=pathlib.Path('/'))
    assert result.returncode == 0, result.stderr
    row = next(line for line in result.stdout.splitlines() if '(+1, -1, -1)' in line
               and 'yes' in line)
    joints = [float(value) for value in re.findall(r'-?\d+\.\d+', row.split('yes')[1])]
    assert len(joints) == 3, row
    for joint, printed in zip(joints, TABLE_2_JOINTS_MM):
        assert joint == pytest.approx(printed, abs=TABLE_2_TOLERANCE_MM), row


def test_ros2_run_names_an_unknown_executable():
    """An executable the package does not have: ros2 run says so and fails."""
    result = run([ROS2, 'run', 'ppm_driver', 'no_such_node'], ros_environment())
    assert result.returncode != 0
    assert 'No executable found' in result.stdout + result.stderr
