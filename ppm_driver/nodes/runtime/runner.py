"""The main() of the node console scripts and of bringup (the ros2/demos pattern, hardened).

* Each executor spins in a thread of its own (:class:`SpinThread`). An exception raised by a
  callback is logged with its traceback and the executor goes on: no request, however wrong,
  takes the process down. Only an executor that keeps failing without doing any work ends the
  process, with exit status 1.
* The main thread waits for SIGINT and SIGTERM. The first one starts an orderly shutdown; any
  further signal is reported and waited out, so an impatient second Ctrl-C (or GNU timeout's
  second signal) cannot break the teardown. Every other thread (rcl, DDS, executors, the servo
  layer) is started with the two signals blocked, so they interrupt no system call but the
  main thread's; one that arrives during the start-up is taken once the start-up is done.
* Shutdown, in this order: every node's ``prepare_shutdown()`` (motion aborted, drives
  disabled and the bus released) while the executors still spin, so goals get their results;
  the executors stop spinning; the callbacks still running are waited for; the nodes are
  destroyed; rclpy is shut down. rclpy 7.1's ``Executor.shutdown(timeout)`` neither waits for
  running callbacks nor for the thread inside ``wait()``, so this module does both itself.
* The teardown has a deadline (:data:`TEARDOWN_DEADLINE_S`, armed when it starts, covering the
  interpreter's own exit): a step that hangs makes the process print every thread's stack on
  stderr and exit with status 1, instead of running on after it was told to stop.
* Exit status: 0 after a signal or an external shutdown, 1 for a start-up error (one line on
  stderr naming the file or parameter), a failed executor or a teardown past its deadline.
"""

import dataclasses
import faulthandler
import gc
import logging
import pathlib
import signal
import sys
import threading
import time
import traceback
from typing import Callable, List, Optional, Sequence

import rclpy
from rclpy.executors import (Executor, ExternalShutdownException, MultiThreadedExecutor,
                             ShutdownException, SingleThreadedExecutor)
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ppm_driver.nodes.errors import NodeError, StartupError
from ppm_driver.nodes.params.spec import check_command_line_parameters, parameter_file_names
from ppm_driver.nodes.runtime.ros_logging import install_library_logging

#: Exceptions that mean "this configuration cannot start": reported in one line, exit code 1.
#: (The libraries' configuration errors, e.g. GeometryError, ServoConfigError and
#: CellConfigError, are ValueErrors, and so is UnicodeDecodeError; a missing file is an
#: OSError.)
STARTUP_ERRORS = (NodeError, ValueError, OSError)
#: Longest wait of one spin_once [s]: how late a spin thread notices that it should stop.
SPIN_SLICE_S = 0.1
#: An executor that raises this many times in a row (no callback in between succeeding)
#: is broken rather than hit by one bad callback: the process ends with exit status 1.
MAX_CONSECUTIVE_FAILURES = 50
#: Period [s] at which the main thread looks at the spin threads while it waits for a signal.
SIGNAL_POLL_S = 0.1
#: Longest wait for the running callbacks at each step of the shutdown [s].
SHUTDOWN_TIMEOUT_S = 10.0
#: Longest teardown after the spin ends [s], the interpreter's exit included: beyond it the
#: stacks of all threads go to stderr and the process exits with status 1. A clean teardown
#: takes well under a second; each bounded step above may take SHUTDOWN_TIMEOUT_S.
TEARDOWN_DEADLINE_S = 25.0
#: How long a node waits for DDS discovery before deciding that no other process already
#: serves its name [s]. Loopback discovery of a running process takes a few 100 ms on a quiet
#: machine and over 1.5 s on a loaded one.
DUPLICATE_CHECK_S = 3.0
#: The signals that stop the process: only the main thread takes them.
STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})
#: Exit status of a process that could not start or whose executor broke.
EXIT_FAILURE = 1
#: Appended to a node's ``--help``.
HELP_FOOTER = ('\n\nusage: <node> [--ros-args -r __ns:=/NS -p NAME:=VALUE --params-file FILE ...]'
               '\nParameters: docs/parameters.md. Stop with SIGINT or SIGTERM.')

LOGGER = logging.getLogger('ppm_driver.nodes')


@dataclasses.dataclass
class ExecutorSpec:
    """Nodes that share one executor, and how many threads it has (1: single-threaded)."""

    nodes: Sequence[Node]
    threads: int = 1
    name: str = 'ros-executor'


@dataclasses.dataclass
class Launch:
    """What a console script runs: its executors, and an optional start step.

    Nodes log their ``ready_message`` (if any) once every node is built, so that a start-up
    error is the only line a failed start prints. ``start`` runs in the main thread once the
    executors spin and no other process serves these nodes' names (e.g. configure and enable
    the drives, start the demo cycle); a start-up error raised there ends the process with
    exit status 1.
    """

    executors: List[ExecutorSpec]
    start: Optional[Callable[[], None]] = None

    @property
    def nodes(self) -> List[Node]:
        """Return every node, in the order given."""
        return [node for spec in self.executors for node in spec.nodes]


class SpinThread:
    """One executor spinning in a thread of its own; a failing callback is logged, not fatal."""

    def __init__(self, spec: ExecutorSpec) -> None:
        self.spec = spec
        self.executor: Executor = (MultiThreadedExecutor(num_threads=spec.threads)
                                   if spec.threads > 1 else SingleThreadedExecutor())
        for node in spec.nodes:
            self.executor.add_node(node)
        self._logger = spec.nodes[0].get_logger() if spec.nodes else None
        self._stop = threading.Event()
        self.broken: Optional[str] = None
        self._thread = threading.Thread(target=self._run, name=spec.name, daemon=True)

    def start(self) -> None:
        """Start spinning."""
        self._thread.start()

    def alive(self) -> bool:
        """Whether the thread still spins."""
        return self._thread.is_alive()

    def _run(self) -> None:
        failures = 0
        context = self.executor.context
        while not self._stop.is_set() and context.ok():
            try:
                self.executor.spin_once(timeout_sec=SPIN_SLICE_S)
                failures = 0
            except (ExternalShutdownException, ShutdownException):
                return
            except Exception as error:   # noqa: B902 - a callback's error must not end the spin
                failures += 1
                self._report(error)
                if failures >= MAX_CONSECUTIVE_FAILURES:
                    self.broken = (f'executor {self.spec.name} failed {failures} times in a row, '
                                   f'last: {type(error).__name__}: {error}')
                    return

    def _report(self, error: BaseException) -> None:
        text = ''.join(traceback.format_exception(type(error), error, error.__traceback__))
        message = f'a callback raised {type(error).__name__}: {error} (ignored)\n{text}'
        if self._logger is not None:
            self._logger.error(message)
        else:
            LOGGER.error(message)

    def stop(self, timeout: float) -> None:
        """Stop spinning, then wait for the callbacks still running (at most ``timeout``).

        A multi-threaded executor may still have callbacks queued in its thread pool that
        start after the spin loop ended; they need the executor's guard condition, which
        ``Executor.shutdown`` destroys. The pool (rclpy 7.1: ``_executor``) is drained first.
        """
        self._stop.set()
        self._thread.join(timeout)
        pool = getattr(self.executor, '_executor', None)
        if pool is not None:
            pool.shutdown(wait=True)
        wait_for_callbacks(self.executor, timeout)
        self.executor.shutdown(timeout_sec=0.0)


def wait_for_callbacks(executor: Executor, timeout: float) -> bool:
    """Wait until no callback of ``executor`` runs; False on timeout.

    rclpy 7.1 tracks running callbacks in ``Executor._work_tracker`` but its ``shutdown``
    never waits on it (it tests the flag it has just set); the tracker is the only record.
    """
    tracker = getattr(executor, '_work_tracker', None)
    return True if tracker is None else bool(tracker.wait(timeout))


class _SignalLatch:
    """Turns SIGINT/SIGTERM into one shutdown request; later signals are only reported."""

    def __init__(self) -> None:
        self.requested = threading.Event()
        self.first: Optional[str] = None

    def __call__(self, signum: int, frame: object) -> None:
        if self.requested.is_set():
            print(f'[ppm_driver] {signal.Signals(signum).name} again: shutdown in progress, '
                  'waiting for it to finish', file=sys.stderr, flush=True)
            return
        self.first = signal.Signals(signum).name
        self.requested.set()

    def install(self) -> None:
        """Take SIGINT and SIGTERM (also where SIGINT was inherited as ignored)."""
        signal.signal(signal.SIGINT, self)
        signal.signal(signal.SIGTERM, self)


def check_not_running_elsewhere(nodes: Sequence[Node], wait: float = DUPLICATE_CHECK_S) -> None:
    """Refuse to serve a node name that another process already serves (StartupError).

    Two drivers in one namespace and DDS domain would both execute every goal (on a cell: two
    CANopen masters on one bus). Waits up to ``wait`` for discovery; the graph then lists a
    fully qualified name twice when another process has a node of that name.
    """
    if not nodes:
        return
    ours = {node.get_fully_qualified_name() for node in nodes}
    deadline = time.monotonic() + wait
    while True:
        seen: dict = {}
        for name, namespace in nodes[0].get_node_names_and_namespaces():
            full = (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name
            seen[full] = seen.get(full, 0) + 1
        duplicates = sorted(name for name in ours if seen.get(name, 0) > 1)
        if duplicates:
            raise StartupError(
                f'{", ".join(duplicates)} already running in another process in ROS domain '
                f'{nodes[0].context.get_domain_id()}: stop it first, or use another namespace '
                '(bringup --namespace, or --ros-args -r __ns:=/NAME)')
        if time.monotonic() >= deadline:
            return
        time.sleep(0.1)


def checked(node: Node, *checks: Callable[[Node], None]) -> Node:
    """Return ``node`` once every check passed; destroy it first when one raises."""
    try:
        for check in checks:
            check(node)
    except BaseException:
        node.destroy_node()
        raise
    return node


def check_parameter_files(args: Sequence[str]) -> None:
    """Refuse an unreadable ``--params-file`` with one line naming it, before rcl parses it."""
    for flag, path in zip(args, list(args)[1:]):
        if flag == '--params-file':
            parameter_file_names(pathlib.Path(path))


def run_nodes(build: Callable[[], 'Launch | Sequence[Node]'], args: Optional[List[str]] = None,
              threads: int = 1, usage: Optional[str] = None,
              teardown_deadline: float = TEARDOWN_DEADLINE_S) -> int:
    """Initialise rclpy, build the nodes, spin until a signal, shut down in order.

    ``build`` (called after ``rclpy.init``) returns a :class:`Launch`, or a list of nodes that
    share one executor of ``threads`` threads. ``-h``/``--help`` outside the ROS arguments
    prints ``usage`` instead and starts nothing. Returns the exit status. Meant for a
    process's main(): the teardown deadline ``teardown_deadline`` [s] ends the process.
    """
    argv = sys.argv if args is None else args
    if usage is not None and {'-h', '--help'} & set(_own_arguments(argv)):
        print(usage.strip() + HELP_FOOTER)
        return 0
    logging.basicConfig(level=logging.WARNING, format='[%(levelname)s] [%(name)s]: %(message)s')
    latch = _SignalLatch()
    latch.install()
    try:
        check_parameter_files(argv)
    except NodeError as error:
        print(f'error: {_one_line(error)}', file=sys.stderr)
        return EXIT_FAILURE
    signal_mask = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:   # noqa: B902 - rcl's parse errors are plain RCLErrors
        signal.pthread_sigmask(signal.SIG_SETMASK, signal_mask)
        print(f'error: cannot start ROS: {_one_line(error)}', file=sys.stderr)
        return EXIT_FAILURE
    launch: Optional[Launch] = None
    spinners: List[SpinThread] = []
    undo_logging: Callable[[], None] = lambda: None
    status = 0
    try:
        try:
            built = build()
            launch = built if isinstance(built, Launch) else Launch(
                [ExecutorSpec(list(built), threads)])
            undo_logging = install_library_logging(launch.nodes)
            check_command_line_parameters(launch.nodes, argv)
            check_not_running_elsewhere(launch.nodes)
            spinners = [SpinThread(spec) for spec in launch.executors]
            for spinner in spinners:
                spinner.start()
            for node in launch.nodes:
                if getattr(node, 'ready_message', None):
                    node.get_logger().info(node.ready_message)
            if launch.start is not None and not latch.requested.is_set():
                launch.start()
        except STARTUP_ERRORS as error:
            print(f'error: {_one_line(error)}', file=sys.stderr)
            return EXIT_FAILURE
        signal.pthread_sigmask(signal.SIG_SETMASK, signal_mask)
        status = _wait(latch, spinners)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, signal_mask)
        _arm_teardown_deadline(teardown_deadline)
        _shut_down(launch, spinners, undo_logging)
        del launch, spinners
        gc.collect()   # free native objects (Ruckig) before the interpreter's own teardown
    return status


def _arm_teardown_deadline(seconds: float) -> None:
    """After ``seconds``, print every thread's stack and exit with status 1 (faulthandler)."""
    try:
        faulthandler.dump_traceback_later(seconds, exit=True, file=sys.stderr)
    except (RuntimeError, ValueError, OSError, AttributeError) as error:   # no usable stderr
        LOGGER.warning(f'teardown deadline not armed: {error}')


def _wait(latch: _SignalLatch, spinners: Sequence[SpinThread]) -> int:
    """Wait for a shutdown request; return the exit status."""
    while not latch.requested.wait(SIGNAL_POLL_S):
        if not rclpy.ok():
            return 0   # external shutdown
        for spinner in spinners:
            if spinner.broken is not None:
                print(f'error: {spinner.broken}', file=sys.stderr)
                return EXIT_FAILURE
    print(f'[ppm_driver] {latch.first}: shutting down (motion stopped, drives disabled, bus '
          'released)', file=sys.stderr, flush=True)
    return 0


def _shut_down(launch: Optional[Launch], spinners: Sequence[SpinThread],
               undo_logging: Callable[[], None]) -> None:
    nodes = launch.nodes if launch is not None else []
    for node in reversed(nodes):
        prepare = getattr(node, 'prepare_shutdown', None)
        if prepare is not None:
            try:
                prepare()
            except Exception as error:   # noqa: B902 - teardown goes on whatever one node does
                node.get_logger().error(f'prepare_shutdown failed: {error}')
    for spinner in spinners:
        wait_for_callbacks(spinner.executor, SHUTDOWN_TIMEOUT_S)
    for spinner in spinners:
        spinner.stop(SHUTDOWN_TIMEOUT_S)
    undo_logging()
    for node in reversed(nodes):
        try:
            node.destroy_node()
        except Exception as error:   # noqa: B902 - destroy the others all the same
            LOGGER.error(f'destroying {node.get_name()} failed: {error}')
    rclpy.try_shutdown()


def _own_arguments(argv: Sequence[str]) -> List[str]:
    """Return the arguments outside ``--ros-args ... [--]`` (without parsing those)."""
    own, inside = [], False
    for arg in list(argv)[1:]:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif not inside:
            own.append(arg)
    return own


def _one_line(error: BaseException) -> str:
    return ' '.join(str(error).split()) or type(error).__name__
