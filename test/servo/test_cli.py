"""``ppm-servo``: commands against in-process fake drives; clear errors, exit codes."""

import pathlib
import re
import subprocess
import sys
from typing import List

import pytest
import yaml

from ppm_driver.config_paths import find_config
from ppm_driver.fake_drives import FakeDriveSet
from ppm_driver.servo import cli
from support.can_capture import Capture
from support.vendor_files import SHIPPED_EDS


def run_cli(capsys: pytest.CaptureFixture, channel: str, args: List[str]) -> tuple:
    """Run ppm-servo in this process on the test's virtual channel; return (rc, out, err)."""
    code = cli.main(['--config', 'servo_sim', '--interface', 'virtual', '--channel', channel]
                    + args)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def nmt_frames(capture: Capture) -> list:
    """Return the NMT frames seen."""
    return [data for can_id, data, *_ in capture.frames() if can_id == 0x000]


def test_status_reads_and_changes_nothing(capsys: pytest.CaptureFixture, channel: str,
                                          capture: Capture, fakes: FakeDriveSet) -> None:
    """The status command lists each drive's state by SDO and sends no NMT command."""
    assert fakes.wait_booted(2.0)
    code, out, _ = run_cli(capsys, channel, ['status'])
    assert code == 0
    assert out.count('SWITCH ON DISABLED') == 3 and 'error code 0x0000' in out
    assert nmt_frames(capture) == []


def test_move_one_axis(capsys: pytest.CaptureFixture, channel: str, capture: Capture,
                       fakes: FakeDriveSet) -> None:
    """Moving y2 to 10 mm: its drive ends at 10000 counts, the others stay where they are."""
    code, out, err = run_cli(capsys, channel, ['--units', 'mm', 'move', 'y2', '10',
                                               '--speed', '0.05'])
    assert code == 0, err
    assert abs(fakes[2].position - 10_000) <= 20
    assert fakes[1].position == 0 and fakes[3].position == 0
    assert 'y2' in out and '10.0' in out


def test_move_beyond_limit_sends_nothing(capsys: pytest.CaptureFixture, channel: str,
                                         capture: Capture, fakes: FakeDriveSet) -> None:
    """A target outside the software limits is refused before the bus is opened."""
    code, _, err = run_cli(capsys, channel, ['move', 'y1', '5'])
    assert code == 1
    assert 'LimitError' in err and 'outside the software limits' in err
    assert nmt_frames(capture) == [] and all(d.position == 0 for d in fakes)


@pytest.mark.parametrize('args, words', [
    (['move', 'y7', '0.1'], 'no axis'),
    (['move', 'y1', '0.1', '--speed', '3'], 'max_velocity'),
])
def test_bad_arguments_are_clear(capsys: pytest.CaptureFixture, channel: str, args: List[str],
                                 words: str) -> None:
    """Unknown axis or too fast: exit 1 with a one-line reason."""
    code, _, err = run_cli(capsys, channel, args)
    assert code == 1 and words in err and 'Traceback' not in err


def test_home_enable_disable(capsys: pytest.CaptureFixture, channel: str,
                             fakes: FakeDriveSet) -> None:
    """Homing leaves the drives homed and switched on; enable holds; disable switches off."""
    code, out, err = run_cli(capsys, channel, ['home'])
    assert code == 0, err
    assert out.count('homed yes') == 3 and out.count('SWITCHED ON') == 3
    code, out, err = run_cli(capsys, channel, ['enable', '--hold', '0.3'])
    assert code == 0, err
    assert 'holding position' in out
    code, out, err = run_cli(capsys, channel, ['disable'])
    assert code == 0 and out.count('SWITCHED ON') == 3


def test_no_drives_on_the_bus(capsys: pytest.CaptureFixture, channel: str) -> None:
    """The status command without drives: every one reported unreachable, exit 1."""
    code, out, _ = run_cli(capsys, channel, ['status'])
    assert code == 1 and out.count('not reachable') == 3


def test_no_bus_is_a_message_not_a_traceback() -> None:
    """A missing CAN interface: exit 1, 'BusError' and the channel, no traceback."""
    result = subprocess.run(
        [sys.executable, '-m', 'ppm_driver.servo.cli', '--interface', 'socketcan', '--channel',
         'ppmnosuch0', 'status'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'BusError' in result.stderr and 'ppmnosuch0' in result.stderr
    assert 'Traceback' not in result.stderr


def test_trapezoid_ends_at_goal_within_limits() -> None:
    """The commissioning ramp is monotonic, ends exactly at the goal, respects the speed."""
    dt = 0.002
    path = list(cli.trapezoid(0.0, -0.05, 0.02, 0.2, dt))
    assert path[-1] == -0.05
    steps = [b - a for a, b in zip([0.0] + path, path)]
    assert all(step <= 1e-12 for step in steps)
    assert max(abs(step) for step in steps) <= 0.02 * dt * (1 + 1e-9)


def config_with_eds(tmp_path: pathlib.Path, eds_text: str) -> str:
    """Write servo_sim.yaml with an EDS of the given text beside it; return the YAML path."""
    (tmp_path / 'drive.eds').write_text(eds_text)
    data = yaml.safe_load(find_config('servo_sim.yaml').read_text())
    data['eds'] = 'drive.eds'
    path = tmp_path / 'servo.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_status_of_drives_without_an_error_code_object(
        capsys: pytest.CaptureFixture, channel: str, tmp_path: pathlib.Path,
        fakes: FakeDriveSet) -> None:
    """An EDS without 0x603F: status reports every drive, 'error code -', exit 0."""
    text = re.sub(r'^\[603F\]\n(?:[^\[\n].*\n|\n)*', '', SHIPPED_EDS.read_text(), flags=re.M)
    assert '[603F]' not in text
    assert fakes.wait_booted(2.0)
    code, out, err = cli_with_config(capsys, channel, config_with_eds(tmp_path, text),
                                     ['status'])
    assert code == 0, err
    assert out.count('error code -') == 3 and 'not reachable' not in out


def test_an_unloadable_eds_is_one_line(capsys: pytest.CaptureFixture, channel: str,
                                       tmp_path: pathlib.Path) -> None:
    """An EDS canopen cannot load: exit 1, one line naming the file and the line."""
    text = SHIPPED_EDS.read_text().replace('DataType=0x0007', 'DataType=seven', 1)
    line = text.splitlines().index('DataType=seven') + 1
    code, _, err = cli_with_config(capsys, channel, config_with_eds(tmp_path, text), ['status'])
    assert code == 1 and 'Traceback' not in err
    assert err.count('\n') == 1 and f'drive.eds:{line}: ' in err and 'ServoConfigError' in err


def cli_with_config(capsys: pytest.CaptureFixture, channel: str, config: str,
                    args: List[str]) -> tuple:
    """Run ppm-servo with a config file on the test's virtual channel; (rc, out, err)."""
    code = cli.main(['--config', config, '--interface', 'virtual', '--channel', channel]
                    + args)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


#: Every object the master can do without (CiA 402 optional, and 0x603F, 0x60A9, 0x6502).
OPTIONAL_OBJECTS = (0x603F, 0x605A, 0x6065, 0x6066, 0x607C, 0x607D, 0x607F, 0x6085, 0x6098,
                    0x6099, 0x609A, 0x60A9, 0x60C2, 0x60C5, 0x6502)


def test_commissioning_without_any_optional_object(
        capsys: pytest.CaptureFixture, channel: str, tmp_path: pathlib.Path,
        fakes: FakeDriveSet) -> None:
    """An EDS with none of the optional objects: status, disable, enable and move all work."""
    text = SHIPPED_EDS.read_text()
    for index in OPTIONAL_OBJECTS:
        text = re.sub(rf'^\[{index:04X}(sub\d+)?\]\n(?:[^\[\n].*\n|\n)*', '', text, flags=re.M)
    assert not any(f'[{index:04X}]' in text for index in OPTIONAL_OBJECTS)
    config = config_with_eds(tmp_path, text)
    assert fakes.wait_booted(2.0)
    for args in (['status'], ['disable'], ['enable', '--hold', '0.2'],
                 ['--units', 'mm', 'move', 'y1', '5', '--speed', '0.05']):
        code, out, err = cli_with_config(capsys, channel, config, args)
        assert code == 0, f'{args}: {err}'
        assert 'not reachable' not in out
    assert abs(fakes[1].position - 5_000) <= 20
