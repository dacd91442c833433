"""The main() pattern shared by the node console scripts (as in ros2/demos on Jazzy)."""

import logging
import sys
from typing import Callable, List, Optional, Sequence

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from ppm_driver.nodes.errors import NodeError

#: Exceptions that mean "this configuration cannot start": reported in one line, exit code 1.
#: (The libraries' configuration errors, e.g. GeometryError and ServoConfigError, are
#: ValueErrors; a missing geometry or parameter file is an OSError.)
STARTUP_ERRORS = (NodeError, ValueError, OSError)
#: Format of the libraries' Python log records (servo, motion), close to rclpy's console.
LOG_FORMAT = '[%(levelname)s] [%(name)s]: %(message)s'


def run_nodes(build: Callable[[], Sequence[Node]], args: Optional[List[str]] = None,
              executor: Optional[Callable[[], Executor]] = None) -> int:
    """Initialise rclpy, build the nodes, spin until shutdown, then clean up.

    ``build`` creates the nodes (after ``rclpy.init``); a start-up error is logged with its
    message and gives exit code 1. Ctrl-C and an external shutdown end the spin normally.
    """
    logging.basicConfig(level=logging.WARNING, format=LOG_FORMAT)
    logging.getLogger('ppm_driver').setLevel(logging.INFO)
    rclpy.init(args=args)
    nodes: Sequence[Node] = ()
    try:
        try:
            nodes = build()
        except STARTUP_ERRORS as error:
            print(f'error: {error}', file=sys.stderr)
            return 1
        spinner = (executor or SingleThreadedExecutor)()
        for node in nodes:
            spinner.add_node(node)
        spinner.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
