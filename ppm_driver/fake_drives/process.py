"""``ppm-fake-drive`` as a child process: started, asked and stopped by its parent.

:class:`FakeDriveProcess` runs ``python -m ppm_driver.fake_drives.cli --stdin-control`` on a
bus that crosses processes (``ppm_ipc``, or ``socketcan`` on vcan), waits for its ready line
and talks to it over its stdin and stdout (one command, one JSON reply).  It is a
:class:`~ppm_driver.child_process.LifelineChild`: in a session of its own (a Ctrl-C meant for
the parent does not stop the drives while the parent's master shuts down in order), ending
when its stdin closes: on :meth:`close`, and when the parent dies, even by SIGKILL.
``bringup --sim``, the servo benchmark and the tests use it.
"""

import itertools
import json
import threading
from typing import Dict, Mapping, Optional, Sequence, Tuple

from ppm_driver.child_process import ChildStartError, LifelineChild
from ppm_driver.fake_drives.errors import FakeDriveError
from ppm_driver.fake_drives.faults import FaultKind

#: How long the child may take to print its ready line [s] (imports, EDS, bus).
READY_TIMEOUT_S = 30.0
#: How long one command may wait for its reply [s].
REPLY_TIMEOUT_S = 5.0
#: How long close() waits for the child to exit before killing it [s].
EXIT_TIMEOUT_S = 5.0
READY_PREFIX = 'ppm-fake-drive ready'


class FakeDriveProcess:
    """Fake CiA 402 drives in a process of their own (see the module docstring).

    :param interface: python-can interface of the bus (``ppm_ipc``, ``socketcan``).
    :param channel: its channel.
    :param node_ids: node IDs of the drives.
    :param profile: drive profile name (default: the CLI's, ``strict``).
    :param drive_file: a vendor's EDS/DCF file the drives are built from (``--drive-file``).
    :param units: ``--velocity-unit-counts``, ``--acceleration-unit-counts`` and
        ``--counts-per-revolution`` of the drives' units (e.g. Copley's 0.1 and 10), by name
        without the dashes (``{'velocity-unit-counts': 0.1}``).
    :param initial_positions: per node ID, physical position at power-on [counts].
    :param stroke: mechanical end stops (low, high) [counts] of every slider.
    :param env: environment of the child (default: this process's).
    :param ready_timeout: how long to wait for its ready line [s].
    :param priority: SCHED_FIFO priority of its threads (0: the normal scheduler).
    :raises FakeDriveError: when the child does not come up (its last error line says why).
    """

    def __init__(self, interface: str, channel: str, node_ids: Sequence[int],
                 profile: Optional[str] = None,
                 initial_positions: Optional[Mapping[int, int]] = None,
                 stroke: Optional[Tuple[int, int]] = None,
                 env: Optional[Mapping[str, str]] = None,
                 ready_timeout: float = READY_TIMEOUT_S, priority: int = 0,
                 drive_file: Optional[str] = None,
                 units: Optional[Mapping[str, float]] = None) -> None:
        arguments = ['--interface', interface, '--channel', channel, '--stdin-control']
        for node_id in node_ids:
            arguments += ['--node-id', str(node_id)]
        if profile is not None:
            arguments += ['--profile', profile]
        if drive_file is not None:
            arguments += ['--drive-file', str(drive_file)]
        for name, value in (units or {}).items():
            arguments.append(f'--{name}={value:g}')
        for node_id, counts in (initial_positions or {}).items():
            arguments += ['--initial-position', f'{node_id}:{int(counts)}']
        if priority:
            arguments += ['--priority', str(int(priority))]
        if stroke is not None:
            arguments.append(f'--stroke={int(stroke[0])}:{int(stroke[1])}')   # may start with -
        self.interface, self.channel = interface, channel
        self._lock = threading.Lock()
        self._numbers = itertools.count(1)
        try:
            self._child = LifelineChild('ppm_driver.fake_drives.cli', arguments,
                                        'ppm-fake-drive', env=env, exit_timeout=EXIT_TIMEOUT_S)
        except ChildStartError as exc:
            raise FakeDriveError(str(exc)) from exc
        try:
            self._child.wait_ready(READY_PREFIX, ready_timeout)
        except ChildStartError as exc:
            raise FakeDriveError(f'fake drives on {interface}/{channel} did not start: '
                                 f'{exc.reason}') from exc

    @property
    def pid(self) -> int:
        """Process ID of the child."""
        return self._child.pid

    @property
    def running(self) -> bool:
        """Whether the child runs."""
        return self._child.running

    def _next_line(self, timeout: float) -> str:
        line = self._child.read_line(timeout)
        if line is not None:
            return line
        return '<exited>' if self._child.output_closed else f'<no answer within {timeout:g} s>'

    def last_error(self) -> str:
        """Return the last line the child wrote on its standard error ('' if none)."""
        return self._child.last_error()

    # ------------------------------------------------------------------------------------
    # Commands

    def command(self, text: str, timeout: float = REPLY_TIMEOUT_S) -> Dict[str, object]:
        """Send one control command; return its JSON reply (``ok`` false on any failure)."""
        with self._lock:
            number = next(self._numbers)
            try:
                self._child.write_line(f'#{number} {text}')
            except (OSError, ValueError) as exc:
                return {'ok': False, 'error': f'fake drive process gone ({exc})'}
            while True:
                line = self._next_line(timeout)
                try:
                    reply = json.loads(line)
                except ValueError:
                    return {'ok': False, 'error': f'no reply from the fake drives: {line}'}
                if reply.get('id') == number:
                    return reply              # older replies (timed out before) are skipped

    def inject(self, node_id: int, kind: FaultKind, **options: object) -> Dict[str, object]:
        """Inject a fault into one drive now; return the reply."""
        extra = ' '.join(f'{key}={value}' for key, value in options.items())
        return self.command(f'fault {FaultKind(kind).value} {node_id} {extra}'.strip())

    def clear(self, node_id: int, kind: FaultKind) -> Dict[str, object]:
        """Undo a lasting fault of one drive; return the reply."""
        return self.command(f'clear {FaultKind(kind).value} {node_id}')

    def positions(self) -> Dict[int, int]:
        """Return the position actual values [counts] by node ID; FakeDriveError if none."""
        reply = self.command('positions')
        if not reply.get('ok'):
            raise FakeDriveError(str(reply.get('error')))
        return {int(node): int(value) for node, value in reply['positions'].items()}

    def status(self) -> Dict[str, object]:
        """Return the ``status`` reply (state, NMT state, position, ... per drive)."""
        return self.command('status')

    def close(self) -> None:
        """Stop the child (stdin closed; killed if it does not exit in time)."""
        self._child.close()

    def __enter__(self) -> 'FakeDriveProcess':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
