"""The main() pattern shared by the node console scripts (as in ros2/demos on Jazzy)."""

import logging
import signal
import sys
import threading
from typing import Callable, List, Optional, Sequence

import rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from ppm_driver.nodes.errors import NodeError

#: Exceptions that mean "this configuration cannot start": reported in one line, exit code 1.
#: (The libraries' configuration errors, e.g. GeometryError and ServoConfigError, are
#: ValueErrors; a missing geometry or parameter file is an OSError.)
STARTUP_ERRORS = (NodeError, ValueError, OSError)
#: Format of the libraries' Python log records (servo, motion), close to rclpy's console.
LOG_FORMAT = '[%(levelname)s] [%(name)s]: %(message)s'
#: Period [s] at which the main thread looks for Ctrl-C or SIGTERM while the executor spins.
SIGNAL_POLL = 0.1
#: Longest wait for running callbacks at shutdown [s].
SHUTDOWN_TIMEOUT = 5.0


def _spin(spinner: Executor) -> None:
    """Spin until the executor or the context is shut down."""
    try:
        spinner.spin()
    except ExternalShutdownException:
        pass


def _interrupt(signum: int, frame: object) -> None:
    """Turn SIGTERM into KeyboardInterrupt, so that it shuts down like Ctrl-C."""
    raise KeyboardInterrupt


def run_nodes(build: Callable[[], Sequence[Node]], args: Optional[List[str]] = None,
              executor: Optional[Callable[[], Executor]] = None) -> int:
    """Initialise rclpy, build the nodes, spin until shutdown, then clean up.

    ``build`` creates the nodes (after ``rclpy.init``); a start-up error is logged with its
    message and gives exit code 1. Ctrl-C (SIGINT), SIGTERM and an external shutdown end the
    spin normally.
    """
    logging.basicConfig(level=logging.WARNING, format=LOG_FORMAT)
    logging.getLogger('ppm_driver').setLevel(logging.INFO)
    # Ctrl-C raises KeyboardInterrupt in this thread instead of rclpy's handler shutting the
    # context down under the nodes' own threads (streamer, publishers): the nodes are
    # destroyed first, their threads stopped, and only then is rclpy shut down.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    # Also where SIGINT was inherited as ignored (a background job of a shell script).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    nodes: Sequence[Node] = ()
    spinner: Optional[Executor] = None
    spin_thread: Optional[threading.Thread] = None
    try:
        try:
            nodes = build()
        except STARTUP_ERRORS as error:
            print(f'error: {error}', file=sys.stderr)
            return 1
        spinner = (executor or SingleThreadedExecutor)()
        for node in nodes:
            spinner.add_node(node)
        # The executor spins in a thread of its own; this (main) thread waits in Python, so
        # that it takes Ctrl-C and SIGTERM at once.
        spin_thread = threading.Thread(target=_spin, args=(spinner,), name='ros-executor',
                                       daemon=True)
        spin_thread.start()
        while spin_thread.is_alive():
            spin_thread.join(timeout=SIGNAL_POLL)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if spinner is not None:
            spinner.shutdown(timeout_sec=SHUTDOWN_TIMEOUT)
        if spin_thread is not None:
            spin_thread.join(timeout=SHUTDOWN_TIMEOUT)
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
