"""Lifeline children: ready line, lines both ways, end on close, kill, death with the parent."""

import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time
from typing import Dict

import pytest

from ppm_driver import child_process
from ppm_driver.child_process import ChildStartError, LifelineChild

#: The test child: ``python -m lifeline_child MODE``.
CHILD = '''
import signal, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
mode = sys.argv[1]
if mode == 'fail':
    print('child: cannot open its bus', file=sys.stderr, flush=True)
    sys.exit(3)
if mode == 'silent':
    time.sleep(60)
print('other line' if mode == 'wrong' else 'child ready: ok', flush=True)
if mode == 'stubborn':
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    time.sleep(60)
for line in sys.stdin:
    print('echo ' + line.strip(), flush=True)
'''


@pytest.fixture
def env(tmp_path: pathlib.Path) -> Dict[str, str]:
    """Return an environment in which ``python -m lifeline_child`` runs the test child."""
    (tmp_path / 'lifeline_child.py').write_text(CHILD)
    return dict(os.environ, PYTHONPATH=str(tmp_path))


def _dead(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # A zombie still answers; its state in /proc says it is gone.
    stat = pathlib.Path(f'/proc/{pid}/stat')
    return stat.exists() and stat.read_text().rsplit(')', 1)[1].split()[0] == 'Z'


def test_ready_line_lines_both_ways_and_close(env: Dict[str, str]) -> None:
    """The ready line is returned, a line sent is answered; close ends the child at once."""
    child = LifelineChild('lifeline_child', ['echo'], 'test child', env=env)
    assert child.wait_ready('child ready', 10.0) == 'child ready: ok'
    assert child.running and child.returncode is None
    child.write_line('ping')
    assert child.read_line(5.0) == 'echo ping'
    assert child.read_line(0.05) is None and not child.output_closed
    started = time.monotonic()
    child.close()
    assert time.monotonic() - started < 2.0
    assert child.returncode == 0 and not child.running and child.output_closed


def test_own_session(env: Dict[str, str]) -> None:
    """The child leads a session of its own: a terminal's Ctrl-C does not reach it."""
    with LifelineChild('lifeline_child', ['echo'], 'test child', env=env) as child:
        child.wait_ready('child ready', 10.0)
        assert os.getsid(child.pid) == child.pid != os.getsid(0)


def test_close_kills_a_child_that_does_not_exit(env: Dict[str, str]) -> None:
    """A child that ignores the closed pipe is killed after the exit timeout."""
    child = LifelineChild('lifeline_child', ['stubborn'], 'test child', env=env,
                          exit_timeout=0.3)
    child.wait_ready('child ready', 10.0)
    started = time.monotonic()
    child.close()
    assert 0.3 <= time.monotonic() - started < 3.0
    assert child.returncode == -signal.SIGKILL


def test_child_that_dies_before_ready_says_why(env: Dict[str, str]) -> None:
    """Exit before the ready line: ChildStartError with the child's last error line."""
    child = LifelineChild('lifeline_child', ['fail'], 'test child', env=env)
    with pytest.raises(ChildStartError, match='test child did not start') as raised:
        child.wait_ready('child ready', 10.0)
    assert raised.value.reason == 'child: cannot open its bus'
    assert child.returncode == 3


def test_no_ready_line_in_time(env: Dict[str, str]) -> None:
    """A child that prints nothing: the timeout is the reason, and the child is gone."""
    child = LifelineChild('lifeline_child', ['silent'], 'test child', env=env,
                          exit_timeout=0.3)
    with pytest.raises(ChildStartError) as raised:
        child.wait_ready('child ready', 0.3)
    assert raised.value.reason == 'no ready line within 0.3 s'
    assert not child.running


def test_another_first_line_is_not_ready(env: Dict[str, str]) -> None:
    """A first line without the prefix is the reason."""
    child = LifelineChild('lifeline_child', ['wrong'], 'test child', env=env)
    with pytest.raises(ChildStartError) as raised:
        child.wait_ready('child ready', 10.0)
    assert raised.value.reason == 'other line'


def test_missing_module_is_reported(env: Dict[str, str]) -> None:
    """A module that does not exist: Python's own message is the reason."""
    child = LifelineChild('ppm_no_such_module_here', [], 'test child', env=env)
    with pytest.raises(ChildStartError) as raised:
        child.wait_ready('child ready', 10.0)
    assert 'No module named ppm_no_such_module_here' in raised.value.reason


def test_interpreter_that_cannot_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """No interpreter at all: ChildStartError at construction."""
    monkeypatch.setattr(child_process.sys, 'executable', '/nonexistent/python3')
    with pytest.raises(ChildStartError, match='cannot start test child'):
        LifelineChild('lifeline_child', ['echo'], 'test child')


def test_child_ends_when_its_parent_is_killed(env: Dict[str, str]) -> None:
    """SIGKILL of the parent closes the pipe: the child ends without being told."""
    parent_script = textwrap.dedent('''
        import sys, time
        from ppm_driver.child_process import LifelineChild
        child = LifelineChild('lifeline_child', ['echo'], 'test child')
        child.wait_ready('child ready', 10.0)
        print(child.pid, flush=True)
        time.sleep(60)
    ''')
    parent_env = dict(env, PYTHONPATH=os.pathsep.join([env['PYTHONPATH'], os.getcwd()]))
    parent = subprocess.Popen([sys.executable, '-c', parent_script], stdout=subprocess.PIPE,
                              text=True, env=parent_env)
    try:
        child_pid = int(parent.stdout.readline())
        assert not _dead(child_pid)
        parent.kill()
        parent.wait(5.0)
        deadline = time.monotonic() + 5.0
        while not _dead(child_pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _dead(child_pid)
    finally:
        parent.kill()
        parent.stdout.close()
