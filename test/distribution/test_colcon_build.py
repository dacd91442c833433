"""docs/installation.md's colcon section, done in temporary workspaces: build, ros2 pkg, ros2 run.

A clean copy of the repository (``git ls-files``) is built by colcon (colcon-core, colcon-ros
and colcon-bash from PyPI, in a venv of this test's own cached in ``.cache/colcon-venv``)
against the venv's ROS 2, as on a Jazzy machine after ``source /opt/ros/jazzy/setup.bash``:

* ``workspace``: the documented layout ``ws/src/ppm_driver`` and
  ``colcon build --base-paths src src/ppm_driver/ppm_interfaces``;
* ``symlink``: the repository root itself and ``colcon build --symlink-install --base-paths .
  ppm_interfaces``.

colcon runs in the venv's interpreter, as the ROS interpreter runs it on a Jazzy machine (it
writes that interpreter into the console scripts' ``#!`` line): its own venv's site-packages
come after the venv's own on PYTHONPATH. Then, in ``source install/setup.bash``'s environment,
``ros2 pkg executables ppm_driver`` and ``ros2 run ppm_driver bringup --sim`` serving
``solve_ik`` to ``ros2 service call``. Skipped without the ros2 command line in the venv.
"""

import fcntl
import os
import pathlib
import shlex
import shutil
import subprocess
import sys
from typing import Dict, Iterator, NamedTuple

from .packaging_helpers import dev_tool, REPO, require_ros2, ros_environment, ROS2, run
import pytest
from support.processes import crash_lines, NodeProcess

#: What colcon is made of here (a Jazzy machine has them from python3-colcon-common-extensions).
COLCON_PACKAGES = ('colcon-core', 'colcon-ros', 'colcon-bash')
COLCON_VENV = REPO / '.cache' / 'colcon-venv'
SITE_PACKAGES = f'lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages'
#: Longest wait for installing colcon into its venv, for one colcon build [s].
INSTALL_TIMEOUT = 300.0
BUILD_TIMEOUT = 600.0
#: Longest wait for bringup --sim to say it is ready [s].
STARTUP_TIMEOUT = 90.0
SOLVE_IK = ('ros2 service call /ppm/solve_ik ppm_interfaces/srv/SolveIK '
            '"{y: 0.0, z: 0.6, beta: 0.0}"')

pytestmark = pytest.mark.timeout(1200)


class Workspace(NamedTuple):
    """A built workspace: where colcon ran, its install space, the sourced environment."""

    layout: str
    root: pathlib.Path
    install: pathlib.Path
    env: Dict[str, str]


def colcon_site_packages() -> pathlib.Path:
    """Return the site-packages of the cached colcon venv, creating the venv when needed."""
    COLCON_VENV.parent.mkdir(parents=True, exist_ok=True)
    stamp = COLCON_VENV / 'ppm_colcon_packages.txt'
    wanted = '\n'.join(COLCON_PACKAGES) + '\n'
    with open(COLCON_VENV.parent / 'colcon-venv.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)     # parallel runs of one checkout share the venv
        if stamp.is_file() and stamp.read_text() == wanted:
            return COLCON_VENV / SITE_PACKAGES
        shutil.rmtree(COLCON_VENV, ignore_errors=True)
        environment = ros_environment()
        for command in ([sys.executable, '-m', 'venv', COLCON_VENV],
                        [COLCON_VENV / 'bin' / 'python', '-m', 'pip', 'install', '-q',
                         '--disable-pip-version-check', *COLCON_PACKAGES]):
            result = run(command, environment, timeout=INSTALL_TIMEOUT)
            assert result.returncode == 0, f'{command}:\n{result.stdout}\n{result.stderr}'
        stamp.write_text(wanted)
    return COLCON_VENV / SITE_PACKAGES


def copy_repository(destination: pathlib.Path) -> None:
    """Copy the files git tracks (a clean clone's content, with uncommitted edits) there."""
    listed = subprocess.run(['git', 'ls-files', '-z'], cwd=REPO, stdout=subprocess.PIPE,
                            check=True).stdout.decode().split('\0')
    for relative in filter(None, listed):
        source = REPO / relative
        if source.is_file():
            target = destination / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)


def colcon_build(root: pathlib.Path, *args: str) -> None:
    """Run ``colcon build ARGS`` in ``root`` with the venv's interpreter and ROS."""
    venv_site = pathlib.Path(sys.prefix) / SITE_PACKAGES
    environment = ros_environment()
    environment.update(VIRTUAL_ENV=sys.prefix, CMAKE_PREFIX_PATH=sys.prefix,
                       PYTHONPATH=os.pathsep.join([str(venv_site), str(colcon_site_packages())]))
    command = [sys.executable, '-c', 'import sys; from colcon_core.command import main; '
               'sys.argv[0] = "colcon"; sys.exit(main())', 'build', *args]
    result = run(command, environment, timeout=BUILD_TIMEOUT, cwd=root)
    assert result.returncode == 0, (f'colcon build {" ".join(args)} failed in {root}:\n'
                                    f'{result.stdout[-6000:]}\n{result.stderr[-6000:]}')


def sourced_environment(install: pathlib.Path) -> Dict[str, str]:
    """Return the environment after ``source install/setup.bash`` on top of the venv's ROS."""
    result = run(['bash', '-c', 'source "$1" > /dev/null && env -0', 'sh',
                  install / 'setup.bash'], ros_environment())
    assert result.returncode == 0, result.stderr
    pairs = (item.partition('=') for item in result.stdout.split('\0') if '=' in item)
    return {name: value for name, _, value in pairs}


def ros2(command: str, workspace: Workspace) -> subprocess.CompletedProcess:
    """Run a ``ros2 ...`` command line in the workspace's sourced environment."""
    args = shlex.split(command)
    assert args[0] == 'ros2', command
    return run([ROS2, *args[1:]], workspace.env, cwd=workspace.root)


@pytest.fixture(scope='module', params=['workspace', 'symlink'])
def workspace(request, tmp_path_factory) -> Iterator[Workspace]:
    """Build a clean copy of the repository with colcon in one of the two documented ways."""
    require_ros2()
    root = tmp_path_factory.mktemp(f'colcon_{request.param}')
    if request.param == 'workspace':
        copy_repository(root / 'src' / 'ppm_driver')
        colcon_build(root, '--base-paths', 'src', 'src/ppm_driver/ppm_interfaces')
    else:
        copy_repository(root)
        colcon_build(root, '--symlink-install', '--base-paths', '.', 'ppm_interfaces')
    built = Workspace(request.param, root, root / 'install',
                      sourced_environment(root / 'install'))
    daemon_was_running = 'is running' in ros2('ros2 daemon status', built).stdout
    yield built
    if not daemon_was_running:
        ros2('ros2 daemon stop', built)


def test_the_install_space_holds_the_config_and_no_tests(workspace):
    """share/ppm_driver has package.xml, config/*.yaml, the EDS and every geometry file."""
    share = workspace.install / 'ppm_driver' / 'share' / 'ppm_driver'
    shipped = sorted(path.relative_to(REPO / 'config')
                     for path in (REPO / 'config').rglob('*') if path.is_file())
    assert shipped, 'config/ is empty'
    for relative in shipped:
        assert (share / 'config' / relative).is_file(), f'{relative} not installed'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'ppm_fake_drive.eds').is_file()
    if workspace.layout == 'workspace':
        site = workspace.install / 'ppm_driver' / 'lib' / f'python3.{sys.version_info.minor}'
        top_level = {path.name for path in (site / 'site-packages').iterdir()}
        assert 'ppm_driver' in top_level
        assert not top_level & {'test', 'bench', 'tools', 'docs'}, top_level


def test_ros2_pkg_executables_lists_every_console_script(workspace):
    """``ros2 pkg executables ppm_driver`` lists setup.py's console scripts, from this prefix."""
    prefix = ros2('ros2 pkg prefix ppm_driver', workspace)
    assert prefix.stdout.strip() == str(workspace.install / 'ppm_driver'), prefix
    listed = ros2('ros2 pkg executables ppm_driver', workspace)
    assert listed.returncode == 0, listed.stderr
    expected = {f'ppm_driver {name}' for name in dev_tool().console_scripts()}
    assert len(expected) == 9
    assert set(listed.stdout.split('\n')) - {''} == expected, listed.stdout


def test_the_package_and_its_config_come_from_the_workspace(workspace):
    """The sourced interpreter imports ppm_driver and finds its config in the workspace.

    Not in the repository being tested, nor in the venv (which has its own ament index entry).
    """
    probe = ('import ppm_driver, pathlib; from ppm_driver.config_paths import find_config; '
             'print(pathlib.Path(ppm_driver.__file__).resolve()); '
             'print(find_config("geometry/sorting_cell.yaml").resolve()); '
             'print(find_config("ppm_fake_drive.eds").resolve())')
    result = run([sys.executable, '-c', probe], workspace.env, cwd=pathlib.Path('/'))
    assert result.returncode == 0, result.stderr
    for line in result.stdout.split():
        assert pathlib.Path(line).is_relative_to(workspace.root), result.stdout
    if workspace.layout == 'workspace':
        assert pathlib.Path(result.stdout.split()[1]).is_relative_to(workspace.install)


def test_ros2_run_bringup_sim_serves_solve_ik(workspace, tmp_path):
    """``ros2 run ppm_driver bringup --sim``: ready, answers solve_ik, stops cleanly on Ctrl-C."""
    bringup = NodeProcess([ROS2, 'run', 'ppm_driver', 'bringup', '--sim', '--no-demo-cycle'],
                          tmp_path / 'bringup.log', env=workspace.env)
    try:
        assert bringup.wait_for_log('bringup ready', STARTUP_TIMEOUT), bringup.log()[-4000:]
        answer = ros2(SOLVE_IK, workspace)
        assert answer.returncode == 0, answer.stderr
        assert 'success=True' in answer.stdout, answer.stdout
        assert 'joints=array([-0.16' in answer.stdout, answer.stdout
    finally:
        code = bringup.stop()
    assert code == 0, bringup.log()[-4000:]
    assert not crash_lines(bringup.stderr()), bringup.stderr()
