"""The README's tour, verbatim: every ``ros2`` line of it, in order, against ``tools/dev run``.

The bringup is started the way ``tools/dev run`` starts it (``bringup --sim``, demo cycle
included); the commands run once the demo cycle is done. A line added to the README without an
expectation here fails :func:`test_every_tour_line_has_an_expectation`.
"""

import pathlib
import re

import pytest

from .conftest import DEMO_TIMEOUT, ros2

README = pathlib.Path(__file__).resolve().parents[2] / 'README.md'

#: Commands that run until stopped, and when to stop them [s].
INTERRUPT_AFTER = {'ros2 topic hz /ppm/joint_states': 5.0}

#: What each tour line must print (regular expressions, all of them, on stdout).
EXPECTED = {
    'ros2 node list': [r'/ppm/kinematics', r'/ppm/servo_interface', r'/ppm/state_publisher',
                       r'/ppm/trajectory_streamer'],
    'ros2 lifecycle get /ppm/servo_interface': [r'^active \[3\]'],
    'ros2 topic echo --once /ppm/platform_state': [r'joints:', r'assembly_mode:', r'margins:',
                                                   r'nearest: \w+', r'OPERATION ENABLED'],
    'ros2 topic hz /ppm/joint_states': [r'average rate: (?P<rate>[0-9.]+)'],
    'ros2 service call /ppm/solve_ik ppm_interfaces/srv/SolveIK '
    '"{y: 0.0, z: 0.6, beta: 0.0}"': [r'success=True', r'joints=array\(\[-0\.16'],
    'ros2 action send_goal /ppm/move_to ppm_interfaces/action/MoveTo '
    '"{named_pose: chute_left}" --feedback': [
        r'Goal accepted', r'progress:', r'Goal finished with status: SUCCEEDED'],
    'ros2 action send_goal /ppm/move_to ppm_interfaces/action/MoveTo '
    '"{named_pose: no_such_pose}"': [r'Goal was rejected'],
    'ros2 service call /ppm/stop std_srvs/srv/Trigger': [r'success=True', r'quick stop'],
    'ros2 service call /ppm/enable std_srvs/srv/Trigger': [r'success=True', r'enabled'],
    'ros2 action send_goal /ppm/move_to ppm_interfaces/action/MoveTo '
    '"{named_pose: pick}"': [r'Goal finished with status: SUCCEEDED'],
    'ros2 param get /ppm/trajectory_streamer speed_scaling': [r'Double value is: 1\.0'],
    'ros2 interface show ppm_interfaces/action/MoveTo': [
        r'string named_pose', r'STOPPED=-8', r'# Feedback'],
}
#: The lifecycle state the second ``lifecycle get`` (after the quick stop) must show.
AFTER_STOP = r'^inactive \[2\]'


def tour_lines() -> list:
    """Return the ``ros2`` lines of the README's tour code block, in order."""
    text = README.read_text()
    block = re.search(r'run verbatim by the test suite.*?```bash\n(.*?)```', text, re.S)
    assert block, 'README.md has no tour block'
    return [line.strip() for line in block.group(1).splitlines()
            if line.strip().startswith('ros2 ')]


def test_every_tour_line_has_an_expectation():
    """The README's tour and this test list the same commands."""
    assert set(tour_lines()) == set(EXPECTED)


@pytest.fixture(scope='module')
def cell(start_bringup):
    """``tools/dev run``: bringup --sim with its demo cycle, done."""
    return start_bringup(ready='sorting cycle done', timeout=DEMO_TIMEOUT)


def test_the_tour_runs_verbatim_with_the_documented_output(cell):
    """Each line in README order succeeds and prints what the tour says it shows."""
    seen_lifecycle = 0
    for line in tour_lines():
        result = ros2(line, interrupt_after=INTERRUPT_AFTER.get(line))
        expected = list(EXPECTED[line])
        if line.startswith('ros2 lifecycle get'):
            seen_lifecycle += 1
            expected = expected if seen_lifecycle == 1 else [AFTER_STOP]
        for pattern in expected:
            assert re.search(pattern, result.stdout, re.M), (
                f'{line!r} printed no {pattern!r}:\n{result.stdout}\n{result.stderr}')
        if line in INTERRUPT_AFTER:
            rates = [float(r) for r in re.findall(r'average rate: ([0-9.]+)', result.stdout)]
            assert 25.0 < rates[-1] < 75.0, f'joint_states at {rates[-1]} Hz, configured 50 Hz'
        else:
            assert result.returncode == 0, f'{line!r} exited {result.returncode}:\n' \
                                           f'{result.stderr}'
    assert cell.running(), cell.log()[-3000:]
    assert 'move_to goal rejected: unknown named pose' in cell.log()
