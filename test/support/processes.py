"""Driver processes under test: started with loopback-only DDS, output kept, stopped cleanly.

Every process inherits ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the run's ROS_DOMAIN_ID
(test/conftest.py sets both); :func:`require_local_ros_environment` refuses to start one
without them. Standard output and standard error go to two files, so a test can check that a
clean shutdown printed nothing on stderr.
"""

import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence

#: How long a process gets to exit after SIGINT before it is killed [s]: beyond the runner's
#: own bounds (_runner.SHUTDOWN_TIMEOUT_S, 10 s for callbacks to end, 10 s for the spin
#: thread), so a slow but orderly shutdown on a loaded machine is not taken for a hang.
SHUTDOWN_TIMEOUT = 30.0
#: What stderr of a process that ended cleanly must not contain.
CRASH_MARKERS = ('Traceback', 'terminate called', 'nanobind: leaked', 'never retrieved',
                 'InvalidHandle', 'RCLError', 'Segmentation fault', 'Aborted')


def require_local_ros_environment() -> Dict[str, str]:
    """Return the environment for a node subprocess; refuse one that could leave loopback."""
    environment = dict(os.environ)
    if environment.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST' \
            or not environment.get('ROS_DOMAIN_ID'):
        raise RuntimeError('ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID must be '
                           'set (test/conftest.py does) before a node process starts')
    environment['PYTHONUNBUFFERED'] = '1'
    return environment


def node_command(module: str, *args: str) -> List[str]:
    """Return the command running ``ppm_driver.nodes.<module>`` in this interpreter."""
    return [sys.executable, '-m', f'ppm_driver.nodes.{module}', *args]


class NodeProcess:
    """A driver process; stdout and stderr go to ``<log>.out`` and ``<log>.err``.

    :param command: the command (e.g. :func:`node_command`, or ``ros2 run ...``).
    :param log_path: base name of the two output files.
    :param env: its environment (default: :func:`require_local_ros_environment`).
    """

    def __init__(self, command: Sequence[str], log_path: pathlib.Path,
                 env: Optional[Dict[str, str]] = None) -> None:
        self.log_path = log_path
        self.err_path = log_path.with_suffix('.err')
        self._out = open(log_path, 'w')
        self._err = open(self.err_path, 'w')
        self.command = list(command)
        self.process = subprocess.Popen(
            self.command, stdout=self._out, stderr=self._err,
            env=env or require_local_ros_environment(), start_new_session=True)

    def log(self) -> str:
        """Return everything the process printed so far (stdout, then stderr)."""
        return self.stdout() + self.stderr()

    def stdout(self) -> str:
        """Return what the process printed on standard output so far."""
        if not self._out.closed:
            self._out.flush()
        return self.log_path.read_text()

    def stderr(self) -> str:
        """Return what the process printed on standard error so far."""
        if not self._err.closed:
            self._err.flush()
        return self.err_path.read_text()

    def running(self) -> bool:
        """Whether the process is still alive."""
        return self.process.poll() is None

    def wait_for_log(self, text: str, timeout: float) -> bool:
        """Wait until ``text`` appears in the output (False on timeout or exit)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log():
                return True
            if not self.running():
                return text in self.log()
            time.sleep(0.1)
        return False

    def send_signal(self, signum: int = signal.SIGINT) -> None:
        """Send ``signum`` to the process's group, as a terminal's Ctrl-C does.

        ``ros2 run`` relies on that: it waits for its child to take the same signal.
        """
        if self.running():
            os.killpg(self.process.pid, signum)

    def wait(self, timeout: float = SHUTDOWN_TIMEOUT) -> Optional[int]:
        """Wait for the exit; kill after ``timeout`` and return None."""
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
            return None

    def stop(self, signum: int = signal.SIGINT) -> Optional[int]:
        """Signal, then kill after SHUTDOWN_TIMEOUT; return the exit code (None if killed)."""
        if self.running():
            self.send_signal(signum)
            code = self.wait()
        else:
            code = self.process.returncode
        self._out.close()
        self._err.close()
        return code


def crash_lines(text: str) -> List[str]:
    """Return the lines of ``text`` that show a crash or an unclean teardown."""
    return [line for line in text.splitlines() if any(m in line for m in CRASH_MARKERS)]
