"""Every ros2, ppm-* and tools/dev command in the documentation names something real.

See documented_commands.py for what counts as a command and how each is checked (the real
ros2cli, the package's console scripts, pytest and tools/dev.py). Skipped where the ros2
command line is not installed in the venv.
"""

import pytest

from .documented_commands import Command, check, documented_commands
from .packaging_helpers import require_ros2

COMMANDS = documented_commands()


@pytest.fixture(autouse=True)
def ros2_installed():
    """Skip without the ros2 command line (the ros2 commands cannot be checked then)."""
    require_ros2()


def test_the_documentation_shows_commands_of_every_kind():
    """The extraction finds the README's tour and the tools' commands (not a vacuous pass)."""
    shown = {' '.join(command.words) for command in COMMANDS}
    assert 'ros2 node list' in shown
    assert 'tools/dev run' in shown
    assert any(text.startswith('ppm-kinematics ik ') for text in shown), shown
    assert any(command.where.startswith('docs/') for command in COMMANDS)


@pytest.mark.parametrize('command', COMMANDS, ids=[command.where for command in COMMANDS])
def test_a_documented_command_is_real(command):
    """The executable, its verb or subcommand and each of its flags exist."""
    check(command)


@pytest.mark.parametrize('line, problem', [
    ('ros2 topic echo --no-such-flag /ppm/joint_states', 'has no flag --no-such-flag'),
    ('ros2 launch ppm_driver bringup.launch.py', 'ros2 has the verbs'),
    ('ros2 topic subscribe /ppm/joint_states', 'ros2 topic has the verbs'),
    ('ros2 run ppm_driver no_such_node', 'ros2 pkg executables ppm_driver lists'),
    ('ros2 run ppm_driver bringup --simulation', 'has no flag --simulation'),
    ('ros2 run ppm_driver kinematics --ros-args --param-file x.yaml', 'not a ROS argument'),
    ('ros2 run ppm_driver kinematics --geometry paper_example', 'ROS arguments only'),
    ('ros2 service call /ppm/solve_ik ppm_interfaces/srv/SolveIk "{}"', 'no interface'),
    ('ppm-kinematics ik --geometry paper_example --yy 0', 'has no flag --yy'),
    ('ppm-kinematic ik', "none of setup.py's"),
    ('tools/dev build', 'tools/dev has'),
    ('tools/dev test test/no_such_dir -q', 'no test/no_such_dir'),
    ('tools/dev run --no-such-bringup-flag', 'has no flag --no-such-bringup-flag'),
])
def test_a_command_that_names_nothing_real_fails(line, problem):
    """Stale verbs, flags, executables, types and paths are each caught, with the reason."""
    words = tuple(line.replace('"{}"', '{}').split())
    with pytest.raises(AssertionError, match=problem):
        check(Command(words, 'example'))


def test_usage_notation_and_continuations_are_understood():
    """``[--all]`` is the flag, ``...`` and <placeholders> are skipped, backslashes join."""
    from .documented_commands import code_block_lines, split_commands, usage_words
    text = ('text\n```bash\nppm-plan --geometry sorting_cell \\\n  --from-pose pick\n'
            'cd ws && ros2 run ppm_driver <node>  # a comment\n```\nmore text\n\n'
            '    ppm-servo status\n    ppm-servo home\n\n- a list\n    continued\n')
    lines = list(code_block_lines(text))
    assert lines == [(3, 'ppm-plan --geometry sorting_cell --from-pose pick'),
                     (5, 'cd ws && ros2 run ppm_driver <node>  # a comment'),
                     (9, 'ppm-servo status'), (10, 'ppm-servo home')]
    assert split_commands(lines[1][1]) == [
        ['cd', 'ws'], ['ros2', 'run', 'ppm_driver', 'PLACEHOLDER']]
    assert usage_words(['ppm-kinematics', 'sorting-check', '[--geometry', 'NAME', '...]',
                        '[--json]']) == ['ppm-kinematics', 'sorting-check', '--geometry',
                                         'NAME', '--json']
