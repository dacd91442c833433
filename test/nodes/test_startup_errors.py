"""A configuration that cannot start says why in one line on stderr and exits with status 1.

Each case runs a node's console entry (``python -m ppm_driver.nodes.<module>``) with one bad
input: the line names the parameter or the file, nothing else is printed on stderr (no
traceback, no leaked native objects), and no node was left serving.
"""

import pathlib
import subprocess

import pytest
from support.processes import node_command, require_local_ros_environment

#: Longest a failing start may take [s] (imports, DDS start, the duplicate-name check).
START_TIMEOUT = 60.0
NOT_UTF8 = b'name: cell\nlinks: {a: 0.3\xff\xfe}\n'


def start(module: str, *args: str) -> subprocess.CompletedProcess:
    """Run one node module with ``args``; return its outcome."""
    return subprocess.run(node_command(module, *args), capture_output=True, text=True,
                          timeout=START_TIMEOUT, env=require_local_ros_environment(),
                          stdin=subprocess.DEVNULL)


@pytest.fixture(scope='module')
def files(tmp_path_factory) -> pathlib.Path:
    """Write the bad files of this module; return their folder."""
    folder = tmp_path_factory.mktemp('startup_errors')
    (folder / 'not_utf8.yaml').write_bytes(NOT_UTF8)
    (folder / 'not_utf8_params.yaml').write_bytes(
        b'/**:\n  ros__parameters:\n    frame_id: "\xff"\n')
    (folder / 'pik.yaml').write_text(
        '/**:\n  ros__parameters:\n    named_poses:\n      pik: [0.0, 0.6, 0.0]\n')
    (folder / 'typo.yaml').write_text('/**:\n  ros__parameters:\n    rate:\n      state_hz: 5.0\n')
    return folder


CASES = [
    ('bringup', ['--sim', '--params-file', '{dir}/pik.yaml'], ["'named_poses.pik'"]),
    ('bringup', ['--sim', '--params-file', '{dir}/typo.yaml'], ["'rate.state_hz'"]),
    ('bringup', ['--sim', '--ros-args', '-p', 'rates.state_hz:=abc'], ["'rates.state_hz'"]),
    ('bringup', ['--sim', '--ros-args', '-p', 'no_such_parameter:=1.0'],
     ["'no_such_parameter'"]),
    ('bringup', ['--sim', '--params-file', '{dir}/not_utf8_params.yaml'],
     ['not_utf8_params.yaml']),
    ('bringup', ['--sim', '--geometry', '{dir}/not_utf8.yaml'], ['not_utf8.yaml']),
    ('bringup', ['--sim', '--geometry', '{dir}/missing.yaml'], ['missing.yaml']),
    ('bringup', ['--sim', '--ros-args', '-p', 'servo_config:={dir}/not_utf8.yaml'],
     ['not_utf8.yaml']),
    ('bringup', ['--sim', '--ros-args', '-p', 'motion_config:={dir}/not_utf8.yaml'],
     ['not_utf8.yaml']),
    ('kinematics_node', ['--ros-args', '--params-file', '{dir}/not_utf8_params.yaml'],
     ['not_utf8_params.yaml']),
    ('kinematics_node', ['--ros-args', '-p', 'geometry:=no_such_cell'], ['no_such_cell']),
    ('trajectory_streamer_node', ['--ros-args', '--params-file', '{dir}/pik.yaml'],
     ["'named_poses.pik'"]),
    ('state_publisher_node', ['--ros-args', '-p', 'rates.state_hz:=-5.0'],
     ["'rates.state_hz'"]),
    ('servo_interface_node', ['--ros-args', '-p', 'drives.node_ids:=[1, 1, 2]'],
     ["'drives.node_ids'"]),
]


@pytest.mark.parametrize('module, args, fragments', CASES,
                         ids=[f'{m}:{" ".join(a)}' for m, a, _ in CASES])
def test_a_bad_start_is_one_line_naming_the_cause(files, module, args, fragments):
    """Exit status 1, exactly one line on stderr, naming the parameter or the file."""
    result = start(module, *(arg.format(dir=files) for arg in args))
    assert result.returncode == 1, f'exit {result.returncode}:\n{result.stderr[-3000:]}'
    lines = result.stderr.splitlines()
    assert len(lines) == 1, f'stderr has {len(lines)} lines:\n{result.stderr[-3000:]}'
    assert lines[0].startswith('error: ')
    for fragment in fragments:
        assert fragment in lines[0]


def test_a_parameter_file_setting_only_one_value_starts(tmp_path):
    """A parameter file that sets only frame_id takes every other default: bringup starts."""
    path = tmp_path / 'frame.yaml'
    path.write_text('/**:\n  ros__parameters:\n    frame_id: cell_base\n')
    command = node_command('bringup', '--sim', '--no-demo-cycle', '--namespace', 'frame_only',
                           '--params-file', str(path))
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True, env=require_local_ros_environment())
    try:
        lines = []
        for line in process.stderr:
            lines.append(line)
            if 'bringup ready' in line or line.startswith('error'):
                break
        assert any('bringup ready' in line for line in lines), ''.join(lines)
    finally:
        process.terminate()
        process.wait(30)
    assert process.returncode == 0


@pytest.mark.parametrize('module', ['kinematics_node', 'state_publisher_node',
                                    'trajectory_streamer_node', 'servo_interface_node'])
def test_help_prints_the_usage_and_starts_nothing(module):
    """``--help``: the node's description and usage on stdout, exit 0, nothing on stderr."""
    result = start(module, '--help')
    assert result.returncode == 0 and result.stderr == ''
    assert 'usage: <node> [--ros-args' in result.stdout
    assert 'docs/parameters.md' in result.stdout
