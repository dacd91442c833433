"""Lifeline children: ``python -m MODULE`` processes that end when their parent lets go.

A :class:`LifelineChild` is started with a pipe on its standard input that only the parent
holds.  The child reads that pipe until it closes and then exits, so it ends when the parent
calls :meth:`LifelineChild.close` and also when the parent dies, even by SIGKILL (the kernel
closes the parent's end).  The child runs in a session of its own: a terminal's Ctrl-C meant
for the parent does not reach it, so the parent can shut down in order while the child still
works.

The parent waits for the child's ready line (the first line on its standard output), may send
it lines and read its further output lines; the child's standard error goes to a temporary
file whose last line says why a child failed.  The SYNC cycle process of the servo master and
the ``ppm-fake-drive`` processes of simulations and tests run this way.
"""

import queue
import subprocess
import sys
import tempfile
import threading
from typing import Mapping, Optional, Sequence

#: How long close() waits for the child to exit after closing its stdin, then kills it [s].
EXIT_TIMEOUT_S = 5.0


class ChildStartError(Exception):
    """A lifeline child did not start or did not print its ready line.

    :param message: the whole message.
    :param reason: why, in a few words: the child's last error line, ``'it exited'``,
        ``'no ready line within 30 s'``, or the line it printed instead.
    """

    def __init__(self, message: str, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


class LifelineChild:
    """A ``python -m module`` child that lives while its standard input stays open.

    :param module: the module to run, e.g. ``'ppm_driver.fake_drives.cli'``.
    :param args: its command line arguments.
    :param name: what to call the child in messages, e.g. ``'ppm-fake-drive'``.
    :param env: environment of the child (default: this process's).
    :param pass_fds: file descriptors the child inherits (e.g. a shared memory table).
    :param exit_timeout: how long :meth:`close` waits before it kills the child [s].
    :raises ChildStartError: when the process cannot be started at all.
    """

    def __init__(self, module: str, args: Sequence[str], name: str,
                 env: Optional[Mapping[str, str]] = None, pass_fds: Sequence[int] = (),
                 exit_timeout: float = EXIT_TIMEOUT_S) -> None:
        self.name = name
        self._exit_timeout = exit_timeout
        self._stderr = tempfile.TemporaryFile(mode='w+')
        self._lines: 'queue.Queue[Optional[str]]' = queue.Queue()
        self._output_closed = False
        self._write_lock = threading.Lock()
        try:
            self._process = subprocess.Popen(
                [sys.executable, '-m', module, *args], stdin=subprocess.PIPE,
                stdout=subprocess.PIPE, stderr=self._stderr, text=True, errors='replace',
                bufsize=1, start_new_session=True, pass_fds=tuple(pass_fds),
                env=dict(env) if env is not None else None)
        except OSError as exc:
            self._stderr.close()
            raise ChildStartError(f'cannot start {name}: {exc}', str(exc)) from exc
        self._reader = threading.Thread(target=self._read, name=f'{name}-output',
                                        daemon=True)
        self._reader.start()

    # ------------------------------------------------------------------------------------
    # State

    @property
    def pid(self) -> int:
        """Process ID of the child."""
        return self._process.pid

    @property
    def running(self) -> bool:
        """Whether the child runs."""
        return self._process.poll() is None

    @property
    def returncode(self) -> Optional[int]:
        """Exit status of the child (negative: killed by that signal); None while it runs."""
        return self._process.poll()

    @property
    def output_closed(self) -> bool:
        """Whether the child closed its standard output (it exited, as a rule)."""
        return self._output_closed

    def last_error(self) -> str:
        """Return the last line the child wrote on its standard error ('' if none)."""
        try:
            self._stderr.seek(0)
            lines = [line.strip() for line in self._stderr.read().splitlines()
                     if line.strip()]
        except (OSError, ValueError):
            return ''
        return lines[-1] if lines else ''

    # ------------------------------------------------------------------------------------
    # Lines in and out

    def wait_ready(self, prefix: str, timeout: float) -> str:
        """Wait for the ready line (the first output line, starting with ``prefix``).

        :param prefix: how the ready line starts.
        :param timeout: how long to wait for it [s].
        :returns: the ready line.
        :raises ChildStartError: when another line, no line within ``timeout`` or the end of
            the output comes first; the child is closed (killed if need be).
        """
        line = self.read_line(timeout)
        if line is not None and line.startswith(prefix):
            return line
        if line is not None:
            reason = line
        elif self.output_closed or not self.running:
            reason = 'it exited'
        else:
            reason = f'no ready line within {timeout:g} s'
        reason = self.last_error() or reason
        self.close()
        raise ChildStartError(f'{self.name} did not start: {reason}', reason)

    def read_line(self, timeout: float) -> Optional[str]:
        """Return the child's next output line (stripped).

        :param timeout: how long to wait for it [s].
        :returns: None when no line came within ``timeout`` or the output has ended (see
            :attr:`output_closed`).
        """
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            return None
        if line is None:
            self._lines.put(None)      # the end stays visible to the next reader
        return line

    def write_line(self, text: str) -> None:
        """Send one line to the child's standard input; OSError or ValueError if it is gone."""
        with self._write_lock:
            self._process.stdin.write(text + '\n')
            self._process.stdin.flush()

    def _read(self) -> None:
        try:
            for line in self._process.stdout:
                self._lines.put(line.strip())
        except (OSError, ValueError):
            pass                       # closed under the reader: the output has ended too
        self._output_closed = True
        self._lines.put(None)

    # ------------------------------------------------------------------------------------
    # End

    def close(self) -> None:
        """Close the child's standard input; kill the child if it does not exit in time."""
        process = self._process
        if process.poll() is None:
            try:
                process.stdin.close()
            except OSError:
                pass
            try:
                process.wait(self._exit_timeout)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self._reader.join(self._exit_timeout)    # it reads the output up to its end
        for stream in (process.stdin, process.stdout):
            try:
                stream.close()
            except (OSError, ValueError):
                pass
        self._stderr.close()

    def __enter__(self) -> 'LifelineChild':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
