"""ppm-kinematics: ik, fk, batch CSV, units, JSON, errors, workspace PNG and sorting-check."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ppm_driver.kinematics import load_geometry, Pose, solve_inverse, WorkingMode
from ppm_driver.kinematics.cli import main, WORKSPACE_BETAS

PICK_MM = ['--y', '-84.59', '--z', '428.72', '--beta', '0.3045']


def run(capsys, *argv):
    """Run main(argv); return (status, stdout, stderr)."""
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_ik_json_configured_mode_in_mm(capsys) -> None:
    """The configured mode only, Table 2's starred row, in millimetres."""
    status, out, _ = run(capsys, 'ik', '--geometry', 'paper_example', '--units', 'mm',
                         *PICK_MM, '--json')
    assert status == 0
    record = json.loads(out)
    assert record['input'] == {'y': -84.59, 'z': 428.72, 'beta': 0.3045}
    [solution] = record['solutions']
    assert solution['mode'] == {'u': 1, 'w': -1, 'v': -1} and solution['real'] is True
    assert solution['joints']['y1'] == pytest.approx(-244.59, abs=1e-9)
    assert solution['joints']['y2'] == pytest.approx(303.32, abs=1e-3)
    assert solution['joints']['y3'] == pytest.approx(-252.2789, abs=1e-3)


def test_ik_all_modes_metres(capsys, paper) -> None:
    """--all lists the 8 working modes; non-real ones have null joints; metres by default."""
    status, out, _ = run(capsys, 'ik', '--geometry', 'paper_example', '--y', '-0.08459',
                         '--z', '0.42872', '--beta', '0.3045', '--all', '--json')
    assert status == 0
    solutions = json.loads(out)['solutions']
    assert [s['mode'] for s in solutions] == [m.as_dict() for m in WorkingMode.all()]
    assert [s['real'] for s in solutions] == [False, False, True, True, False, False, True,
                                              True]
    assert solutions[0]['joints'] == {'y1': None, 'y2': None, 'y3': None}
    expected = solve_inverse(paper, Pose(-0.08459, 0.42872, 0.3045), WorkingMode(-1, -1, 1))
    assert solutions[6]['joints']['y2'] == pytest.approx(expected.y2, abs=1e-12)


def test_fk_all_modes(capsys) -> None:
    """Table 1 through the CLI: 8 assembly modes, rows 3-6 not real."""
    status, out, _ = run(capsys, 'fk', '--geometry', 'paper_example', '--units', 'mm',
                         '--y1', '-244.59', '--y2', '303.32', '--y3', '-252.26', '--all',
                         '--json')
    assert status == 0
    solutions = json.loads(out)['solutions']
    assert [s['real'] for s in solutions] == [True, True, False, False, False, False, True,
                                              True]
    assert solutions[0]['mode'] == {'m': 1, 'n': 1, 'q': -1}
    assert solutions[0]['pose']['z'] == pytest.approx(428.7203, abs=1e-3)
    assert solutions[0]['pose']['beta'] == pytest.approx(0.3045, abs=1e-4)
    assert solutions[2]['pose'] == {'y': None, 'z': None, 'beta': None}


def test_table_output(capsys) -> None:
    """Without --json a readable table with units in the header."""
    status, out, _ = run(capsys, 'fk', '--geometry', 'paper_example', '--units', 'mm',
                         '--y1', '-244.59', '--y2', '303.32', '--y3', '-252.26')
    assert status == 0
    header, row = out.strip().splitlines()
    assert 'y1 [mm]' in header and 'beta [rad]' in header and '(+1, +1, -1)' in header
    assert '428.720294' in row and '0.304521' in row


def test_batch_csv_rows_in_order(tmp_path, capsys, cell) -> None:
    """One JSON line per CSV row, in order; an unreachable row gives an error object."""
    batch = tmp_path / 'poses.csv'
    batch.write_text('y,z,beta\n0,600,0\n\n100,316,0.7853981633974483\n0,2000,0\n',
                     encoding='utf-8')
    status, out, _ = run(capsys, 'ik', '--geometry', 'sorting_cell', '--units', 'mm',
                         '--batch', str(batch), '--json')
    assert status == 0
    lines = [json.loads(line) for line in out.strip().splitlines()]
    assert [line['input']['y'] for line in lines] == [0.0, 100.0, 0.0]
    expected = solve_inverse(cell, Pose(0.1, 0.316, 0.7853981633974483))
    assert lines[1]['solutions'][0]['joints']['y3'] == pytest.approx(expected.y3 * 1e3)
    assert 'Eq. (15)' in lines[2]['error'] and 'solutions' not in lines[2]


def test_fk_batch_table_and_header_order(tmp_path, capsys) -> None:
    """Columns may come in any order; the table has one line per row (plus the header)."""
    batch = tmp_path / 'joints.csv'
    batch.write_text('y3,y1,y2\n-0.25226,-0.24459,0.30332\n-0.25226,-0.24459,0.9\n',
                     encoding='utf-8')
    status, out, _ = run(capsys, 'fk', '--geometry', 'paper_example', '--batch', str(batch))
    assert status == 0
    lines = out.strip().splitlines()
    assert len(lines) == 3 and '0.304521' in lines[1] and 'error: ' in lines[2]


@pytest.mark.parametrize('content, message', [
    ('y,z\n0,1\n', 'header must be y,z,beta'),
    ('', 'empty file'),
    ('y,z,beta\n0,nan,0\n', 'line 2: column z'),
    ('y,z,beta\n0,0.4,0\n0,abc,0\n', 'line 3: column z'),
    ('y,z,beta\n0,0.4,0,7\n', 'too many columns'),
    ('y,z,beta\n0,0.4\n', 'line 2: column beta'),
])
def test_bad_batch_files(tmp_path, capsys, content, message) -> None:
    """Bad CSV content: exit 2, a clear message, and nothing on stdout."""
    batch = tmp_path / 'bad.csv'
    batch.write_text(content, encoding='utf-8')
    status, out, err = run(capsys, 'ik', '--geometry', 'paper_example', '--batch', str(batch))
    assert status == 2 and out == '' and message in err


@pytest.mark.parametrize('argv, message', [
    (['ik', '--geometry', 'paper_example', '--y', 'nan', '--z', '0.4', '--beta', '0'],
     'must be finite'),
    (['ik', '--geometry', 'paper_example', '--y', 'one', '--z', '0.4', '--beta', '0'],
     'not a number'),
    (['ik', '--geometry', 'paper_example', '--y', '0', '--z', '0.4'], 'missing --beta'),
    (['ik', '--geometry', 'paper_example', '--y', '0', '--batch', 'x.csv'], 'cannot be combined'),
    (['ik', '--geometry', 'no_such_geometry', '--y', '0', '--z', '0.4', '--beta', '0'],
     'no_such_geometry'),
    (['ik', '--geometry', 'paper_example', '--units', 'inch', '--y', '0', '--z', '0.4',
      '--beta', '0'], 'invalid choice'),
    (['ik', '--geometry', 'paper_example', '--batch', '/no/such/file.csv'], 'cannot read'),
    (['ik', '--geometry', 'sorting_cell', '--y', '1e17', '--z', '0.6', '--beta', '0'],
     'far outside the workspace of geometry \'sorting_cell\': |y|, |z| must be at most 50.0553 m'),
    (['fk', '--geometry', 'paper_example', '--y1', '0', '--y2=-1e9', '--y3', '0'],
     'must be at most 30.2 m'),
    (['fly'], 'invalid choice'),
])
def test_bad_arguments(capsys, argv, message) -> None:
    """Bad flags or values: exit 2 with a clear message on stderr."""
    status, out, err = run(capsys, *argv)
    assert status == 2 and out == '' and message in err


def test_unreachable_single_pose(capsys) -> None:
    """No real solution for a single pose: exit 1 and a one-line reason on stderr."""
    status, out, err = run(capsys, 'ik', '--geometry', 'paper_example', '--y', '0', '--z',
                           '0.9', '--beta', '0')
    assert status == 1 and out == ''
    assert len(err.strip().splitlines()) == 1 and 'Eq. (15)' in err


@pytest.mark.parametrize('geometry, pose, mode', [
    ('sorting_cell_as_printed', ('0', '0.7', '-0.785398'), '(m=+1, n=-1, q=-1)'),
    ('paper_example', ('0', '0', '0'), '(m=-1, n=-1, q=-1)'),
])
def test_pose_of_another_assembly_mode(capsys, geometry, pose, mode) -> None:
    """Poses of another assembly mode: exit 1, the reason (with the mode needed) on stderr."""
    y, z, beta = pose
    status, out, err = run(capsys, 'ik', '--geometry', geometry, '--y', y, '--z', z,
                           '--beta', beta)
    assert status == 1 and out == ''
    assert 'not in the configured assembly mode' in err and f'needs assembly mode {mode}' in err
    status, out, _ = run(capsys, 'ik', '--geometry', geometry, '--y', y, '--z', z,
                         '--beta', beta, '--all')        # all 8 modes: still answered
    assert status == 0 and 'yes' in out


def test_geometry_by_path(tmp_path, capsys) -> None:
    """--geometry accepts a YAML path (a copy of the shipped file gives the same answer)."""
    from ppm_driver.config_paths import resolve_named_or_path
    copy = tmp_path / 'copy.yaml'
    copy.write_bytes(resolve_named_or_path('paper_example', 'geometry').read_bytes())
    outputs = []
    for geometry in ('paper_example', str(copy)):
        status, out, _ = run(capsys, 'ik', '--geometry', geometry, '--units', 'mm', *PICK_MM,
                             '--json')
        assert status == 0
        outputs.append(json.loads(out)['solutions'])
    assert outputs[0] == outputs[1]


def test_subprocess_entry_point(tmp_path) -> None:
    """The module runs as a process (python -m), here with a batch from stdin."""
    result = subprocess.run(
        [sys.executable, '-m', 'ppm_driver.kinematics.cli', 'fk', '--geometry', 'sorting_cell',
         '--batch', '-', '--json', '--all'],
        input='y1,y2,y3\n-0.16,0.6,-0.5\n', capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    record = json.loads(result.stdout)
    assert len(record['solutions']) == 8 and record['input'] == {'y1': -0.16, 'y2': 0.6,
                                                                 'y3': -0.5}


def test_workspace_png(tmp_path, capsys) -> None:
    """The workspace command writes a non-trivial PNG (several colours, usable area shown)."""
    from matplotlib.image import imread
    out = tmp_path / 'map.png'
    status, text, err = run(capsys, 'workspace', '--geometry', 'sorting_cell', '--beta', '0',
                            '0.7853981633974483', '--out', str(out), '--units', 'mm',
                            '--resolution', '40')
    assert status == 0, err
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    pixels = imread(str(out))
    assert pixels.shape[0] > 200 and pixels.shape[1] > 400
    colours = np.unique((pixels[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50
    usable = [float(line.split(': ')[1].split('%')[0]) for line in text.splitlines()
              if line.startswith('beta')]
    assert len(usable) == 2 and all(0 < value < 100 for value in usable)


def test_workspace_default_is_the_papers_task(tmp_path, capsys, cell) -> None:
    """Without --beta the map shows -45, 0 and +45 deg, each with usable area and its chutes."""
    out = tmp_path / 'task.png'
    status, text, err = run(capsys, 'workspace', '--geometry', 'sorting_cell', '--out', str(out),
                            '--resolution', '60')
    assert status == 0, err
    betas = [float(line.split()[2]) for line in text.splitlines() if line.startswith('beta')]
    assert betas == pytest.approx([-np.pi / 4, 0.0, np.pi / 4], abs=1e-6)
    usable = [float(line.split(': ')[1].split('%')[0]) for line in text.splitlines()
              if line.startswith('beta')]
    assert all(value > 0 for value in usable)
    from ppm_driver.kinematics.workspace import workspace_slices
    slices = workspace_slices(cell, WORKSPACE_BETAS, resolution=60)
    assert [piece.usable_fraction > 0 for piece in slices] == [True, True, True]
    on_slices = {name for name, pose in cell.named_poses.items()     # marked on the map
                 if any(abs(pose.beta - beta) < 1e-9 for beta in WORKSPACE_BETAS)}
    assert set(cell.destinations) | {'pick', 'home'} == on_slices


def test_workspace_bad_beta(tmp_path, capsys) -> None:
    """A NaN tilt is refused before any file is written."""
    out = tmp_path / 'map.png'
    status, _, err = run(capsys, 'workspace', '--geometry', 'sorting_cell', '--beta', 'nan',
                         '--out', str(out))
    assert status == 2 and 'finite' in err and not out.exists()


def test_sorting_check_json(capsys) -> None:
    """sorting-check --json: one report per geometry, both sorting cells by default."""
    status, out, _ = run(capsys, 'sorting-check', '--json')
    assert status == 0
    reports = {report['geometry']: report
               for report in (json.loads(line) for line in out.strip().splitlines())}
    assert sorted(reports) == ['sorting_cell', 'sorting_cell_as_printed']
    for report in reports.values():
        assert report['theta']['holds'] is True
        assert 0.2014 <= report['theta']['min_theta_margin_rad'] < 0.21  # Eq. (23): tight at 256
        assert report['theta']['at_beta_deg'] == pytest.approx(4.95, abs=0.05)
        assert report['named_task']['singularity_free'] is True
    printed, offset = reports['sorting_cell_as_printed'], reports['sorting_cell']
    usable = {round(entry['beta_deg']): entry['usable'] for entry in printed['tilts']}
    assert usable == {0: True, 45: True, -45: False}
    assert printed['paper_task_singularity_free'] is False
    assert printed['c3_budget']['fits'] is False
    low, high = printed['usable_tilt_range_deg']
    assert low < -25 and high > 45
    assert low <= np.degrees(load_geometry('sorting_cell_as_printed').named_poses[
        'chute_right'].beta)
    # B3 at l0 = 10 mm: the paper's task fits, in the paper's modes, both chutes at 45 deg.
    assert offset['links_mm']['b3_height'] == 10.0
    usable = {round(entry['beta_deg']): entry['usable'] for entry in offset['tilts']}
    assert usable == {0: True, 45: True, -45: True}
    assert offset['paper_task_singularity_free'] is True and offset['c3_budget']['fits'] is True
    low, high = offset['usable_tilt_range_deg']
    assert low < -45 and high > 45
    assert [entry['name'] for entry in offset['named_task']['destinations']] == list(
        load_geometry('sorting_cell').destinations)
    assert all(entry['usable'] for entry in offset['named_task']['destinations'])


def test_sorting_check_text(capsys) -> None:
    """The text form names each geometry and its verdict."""
    status, out, _ = run(capsys, 'sorting-check')
    assert status == 0 and out.count('Verdict:') == 2
    printed = out[out.index("'sorting_cell_as_printed'"):]
    assert 'NOT singularity-free' in printed and 'NOT usable: needs zc3 - z' in printed
    offset = out[:out.index("'sorting_cell_as_printed'")]
    assert "'sorting_cell'" in offset and 'NOT' not in offset
    status, out, _ = run(capsys, 'sorting-check', '--geometry', 'paper_example')
    assert status == 0 and out.count('Verdict:') == 1 and "'paper_example'" in out
