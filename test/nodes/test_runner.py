"""The process runner (``nodes.runtime.runner``): stop signals and the teardown deadline.

* SIGINT and SIGTERM reach the main thread only: every other thread of a running node process
  (rcl, DDS, the executor's) has them blocked (``/proc/PID/task/*/status``, SigBlk).
* A teardown that hangs does not keep the process alive: a node whose ``prepare_shutdown``
  never returns stands for any step that hangs (a drive that never answers, a DDS call that
  never returns); past the deadline the process prints every thread's stack on stderr and
  exits with status 1.
"""

import pathlib

import signal
import sys
import time

from support.processes import NodeProcess

#: The deadline given to the stuck process [s] (the shipped one is 25 s).
DEADLINE = 2.0
#: How long the process may take beyond the deadline to be gone [s] (a loaded machine).
EXIT_SLACK = 30.0

STUCK_NODE = '''
import sys
import threading

import rclpy.node

from ppm_driver.nodes.runtime.runner import run_nodes


class StuckTeardown(rclpy.node.Node):
    def __init__(self):
        super().__init__('stuck_teardown')
        self.ready_message = 'stuck_teardown ready'

    def prepare_shutdown(self):
        threading.Event().wait()


sys.exit(run_nodes(lambda: [StuckTeardown()], sys.argv, teardown_deadline=float(sys.argv[1])))
'''


def blocked_signals(pid: int) -> dict:
    """Return {thread id: set of blocked signal numbers} of process ``pid``."""
    blocked = {}
    for task in pathlib.Path(f'/proc/{pid}/task').iterdir():
        for line in (task / 'status').read_text().splitlines():
            if line.startswith('SigBlk:'):
                mask = int(line.split()[1], 16)
                blocked[int(task.name)] = {n for n in range(1, 65) if mask >> (n - 1) & 1}
    return blocked


def start_stuck_node(tmp_path) -> NodeProcess:
    """Start the node whose teardown hangs; return it once it serves."""
    command = [sys.executable, '-c', STUCK_NODE, str(DEADLINE),
               '--ros-args', '-r', '__ns:=/teardown_deadline']
    process = NodeProcess(command, tmp_path / 'stuck.log')
    assert process.wait_for_log('stuck_teardown ready', 60.0), process.log()[-2000:]
    return process


def test_only_the_main_thread_takes_the_stop_signals(tmp_path):
    """Every thread but the main one blocks SIGINT and SIGTERM; the main one takes them."""
    process = start_stuck_node(tmp_path)
    try:
        pid = process.process.pid
        blocked = blocked_signals(pid)
        assert len(blocked) > 3   # rcl, DDS and the spin thread exist
        stop_signals = {int(signal.SIGINT), int(signal.SIGTERM)}
        assert not stop_signals & blocked.pop(pid)
        assert all(stop_signals <= mask for mask in blocked.values()), blocked
    finally:
        process.process.kill()
        process.stop()


def test_a_hanging_teardown_ends_with_the_stacks_and_exit_status_1(tmp_path):
    """SIGINT; prepare_shutdown hangs; after the deadline: exit 1, its stack on stderr."""
    process = start_stuck_node(tmp_path)
    try:
        signalled = time.monotonic()
        process.send_signal(signal.SIGINT)
        code = process.wait(DEADLINE + EXIT_SLACK)
        took = time.monotonic() - signalled
        assert code == 1, f'exit {code}\n{process.stderr()[-3000:]}'
        assert took >= DEADLINE
        stderr = process.stderr()
        assert 'Timeout' in stderr and 'in prepare_shutdown' in stderr, stderr[-3000:]
    finally:
        process.stop()
