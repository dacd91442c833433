"""Lint of the package's Python sources: flake8 and pep257 docstrings.

Stand-ins for ament_flake8 and ament_pep257 (not on PyPI): flake8 and pydocstyle, both
configured in setup.cfg (max line length 99; convention pep257 without D100/D104/D105/D107).
"""

import pathlib
import subprocess
import sys
from typing import List

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent
LINTED_DIRS = ('ppm_driver', 'test', 'bench', 'tools')


def python_sources() -> List[str]:
    """Return the Python files under LINTED_DIRS, relative to the repository root."""
    files = []
    for directory in LINTED_DIRS:
        for path in sorted((REPO / directory).rglob('*.py')):
            if '__pycache__' not in path.parts:
                files.append(str(path.relative_to(REPO)))
    return files


def run_linter(args: List[str]) -> subprocess.CompletedProcess:
    """Run a linter module of this interpreter from the repository root (reads setup.cfg)."""
    return subprocess.run([sys.executable, '-m'] + args, cwd=REPO, stdin=subprocess.DEVNULL,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture(scope='module')
def sources() -> List[str]:
    """Python files to lint; this file itself must be among them."""
    files = python_sources()
    assert str(pathlib.Path(__file__).resolve().relative_to(REPO)) in files
    return files


def offenders(output: str) -> List[str]:
    """Return the files named in a linter's report, sorted and without repeats."""
    names = {line.split(':', 1)[0] for line in output.splitlines()
             if line and not line[0].isspace() and ':' in line}
    return sorted(names)


def test_flake8(sources: List[str]) -> None:
    """Every Python file passes flake8 with the configuration of setup.cfg."""
    result = run_linter(['flake8'] + sources)
    assert result.returncode == 0, (
        f'flake8 found problems in {len(offenders(result.stdout))} file(s): '
        f'{", ".join(offenders(result.stdout))}\n{result.stdout}')


def test_pep257(sources: List[str]) -> None:
    """Every Python file, tests included, has pep257 docstrings."""
    # pydocstyle skips test_*.py unless told to match every file.
    result = run_linter(['pydocstyle', r'--match=.*\.py'] + sources)
    assert result.returncode == 0, (
        f'pydocstyle found problems in {len(offenders(result.stdout))} file(s): '
        f'{", ".join(offenders(result.stdout))}\n{result.stdout}')


def test_linters_report_a_bad_file(tmp_path: pathlib.Path) -> None:
    """Both linters, run as above, flag a file with a long line and no docstrings."""
    bad = tmp_path / 'bad_module.py'
    bad.write_text('def f():\n    return "' + 'x' * 100 + '"\n')
    flake8 = run_linter(['flake8', '--config', str(REPO / 'setup.cfg'), str(bad)])
    assert flake8.returncode != 0 and 'E501' in flake8.stdout, flake8.stdout
    pydocstyle = run_linter(['pydocstyle', r'--match=.*\.py', str(bad)])
    assert pydocstyle.returncode != 0 and 'D103' in pydocstyle.stdout, pydocstyle.stdout
