"""ppm-plan: JSON answers, rejected plans exit 0, bad input exits non-zero, plots."""

import json

import pytest

from ppm_driver.kinematics import load_geometry, solve_inverse
from ppm_driver.motion.cli import main


def _run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_json_answer_for_a_feasible_sorting_move(capsys):
    """A feasible plan prints one JSON object with ok true and the smallest margins."""
    code, out, _ = _run(capsys, '--geometry', 'sorting_cell', '--from-pose', 'pick',
                        '--to-pose', 'chute_left', '--to-pose', 'pick', '--json')
    assert code == 0
    answer = json.loads(out)
    assert answer['ok'] is True and answer['reason'] is None
    assert answer['first_violation_time'] is None
    assert answer['duration'] > 0.0 and len(answer['segments']) == 2
    assert answer['min_margins']['parallel_theta'] >= 0.2


def test_rejected_plan_is_an_answer_not_a_crash(capsys):
    """A plan the guards refuse exits 0 with ok false, the reason and the first time."""
    code, out, _ = _run(capsys, '--geometry', 'sorting_cell', '--from-pose', '0,0.3,0',
                        '--to-pose', '0,0.877,-0.7853981633974483', '--space', 'cartesian',
                        '--json')       # both ends usable, the straight line between is not
    assert code == 0
    answer = json.loads(out)
    assert answer['ok'] is False
    assert 'parallel_leg3' in answer['reason']
    assert 0.0 < answer['first_violation_time'] < answer['duration']
    assert any(v['kind'] == 'singularity' for v in answer['violations'])


@pytest.mark.parametrize('option', ['--to-pose', '--from-pose'])
def test_pose_of_another_assembly_mode_is_refused(capsys, option):
    """A pose of another assembly mode as target or start: exit 2, naming the mode it needs."""
    other = '--from-pose' if option == '--to-pose' else '--to-pose'
    code, out, err = _run(capsys, '--geometry', 'sorting_cell_as_printed', other, 'pick',
                          option, '0,0.7,-0.785398')
    assert code == 2 and out == ''
    assert 'not in the configured assembly mode' in err
    assert 'needs assembly mode (m=+1, n=-1, q=-1)' in err


def test_millimetres_and_negative_values(capsys):
    """--units mm scales lengths (not beta); values may start with a minus sign."""
    code, out, _ = _run(capsys, '--geometry', 'paper_example', '--units', 'mm',
                        '--from-pose', '-84.59,428.72,0.3045', '--to-pose', '-84.59,450,-0.18',
                        '--space', 'cartesian', '--json')
    assert code == 0
    in_mm = json.loads(out)
    geometry = load_geometry('paper_example')
    start = solve_inverse(geometry, geometry.named_poses['pick']).as_array()
    code, out, _ = _run(capsys, '--geometry', 'paper_example',
                        '--from-joints', ','.join(str(v) for v in start),
                        '--to-pose', 'chute_right', '--space', 'cartesian', '--json')
    in_m = json.loads(out)
    assert in_mm['ok'] and in_m['ok']
    assert in_mm['length_unit'] == 'mm'
    assert in_mm['duration'] == pytest.approx(in_m['duration'], abs=0.004)
    assert in_mm['min_margins']['knee'] == pytest.approx(
        1000.0 * in_m['min_margins']['knee'], rel=1e-3)
    assert in_mm['min_margins']['parallel_theta'] == pytest.approx(
        in_m['min_margins']['parallel_theta'], rel=1e-3)


def test_text_output_names_the_rejection(capsys):
    """Without --json the answer is a short text naming the first violation."""
    code, out, _ = _run(capsys, '--geometry', 'sorting_cell', '--from-pose', '0,0.3,0',
                        '--to-pose', '0,0.877,-0.7853981633974483', '--space', 'cartesian')
    assert code == 0
    assert out.startswith('REJECTED') and 'first violation at t=' in out
    assert 'parallel_leg3' in out


def test_joints_of_another_working_mode_are_refused(capsys):
    """Table 2's row 8 (u = -1) as a target: refused before planning (exit 2)."""
    code, out, err = _run(capsys, '--geometry', 'paper_example', '--from-pose', 'pick',
                          '--to-joints', '-0.24459,-0.1525,-0.2522789')
    assert code == 2 and out == '' and 'not in the configured working mode' in err


@pytest.mark.parametrize('argv, message', [
    (['--geometry', 'no_such_cell', '--from-pose', 'pick', '--to-pose', 'home'],
     'no_such_cell'),
    (['--geometry', 'sorting_cell', '--from-pose', '1,2', '--to-pose', 'home'],
     'three finite numbers'),
    (['--geometry', 'sorting_cell', '--from-pose', 'pick', '--to-pose', 'nowhere'],
     'named pose'),
    (['--geometry', 'sorting_cell', '--from-pose', 'pick', '--to-pose', 'home',
      '--speed-scaling', '0'], 'speed_scaling'),
    (['--geometry', 'sorting_cell', '--from-pose', 'pick', '--to-pose', '0,5,0'],
     'outside the workspace'),
    (['--geometry', 'sorting_cell', '--from-pose', 'pick', '--to-pose', 'home',
      '--rate', '-5'], 'control_rate'),
])
def test_bad_input_exits_non_zero_with_a_clear_message(capsys, argv, message):
    """Bad input is an error on stderr and a non-zero exit, with nothing on stdout."""
    code, out, err = _run(capsys, *argv)
    assert code == 2
    assert out == '' and message in err


def test_missing_target_is_a_usage_error(capsys):
    """No --to-pose/--to-joints: argparse's usage error (exit 2)."""
    with pytest.raises(SystemExit) as caught:
        main(['--geometry', 'sorting_cell', '--from-pose', 'pick'])
    assert caught.value.code == 2
    assert '--to-pose' in capsys.readouterr().err


def test_plot_writes_a_png(capsys, tmp_path):
    """--plot draws the plan (also a rejected one) into a PNG file."""
    target = tmp_path / 'plan.png'
    code, out, _ = _run(capsys, '--geometry', 'sorting_cell', '--from-pose', '0,0.3,0',
                        '--to-pose', '0,0.877,-0.7853981633974483', '--space', 'cartesian',
                        '--json', '--plot', str(target))
    assert code == 0 and json.loads(out)['plot'] == str(target)
    assert target.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert target.stat().st_size > 10000
