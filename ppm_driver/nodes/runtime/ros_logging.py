"""The libraries' Python logging, forwarded into the nodes' rclpy loggers.

The servo, fake drive and motion libraries log through Python's ``logging`` (they know nothing
about ROS). In a node process those records go to the rclpy logger of the node that owns the
library, as a child logger (e.g. ``ppm.servo_interface.servo``), so they reach the console with
rclpy's format and timestamp and ``/rosout`` where ``ros2 topic echo /rosout`` shows them.

A node names the library loggers it owns in its class attribute ``LIBRARY_LOGGERS``: a
mapping from a Python logger name to the child name under the node's own logger.
"""

import logging
from typing import Callable, Dict, List, Sequence

from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node

#: Python logger of the whole package; records of loggers no node owns go to the first node.
PACKAGE_LOGGER = 'ppm_driver'
#: Level of the package's Python loggers in a node process.
LIBRARY_LEVEL = logging.INFO


class RclpyHandler(logging.Handler):
    """A logging handler writing each record to one rclpy logger at the matching severity."""

    def __init__(self, logger: RcutilsLogger) -> None:
        super().__init__()
        self._logger = logger
        self.setFormatter(logging.Formatter('%(message)s'))

    def emit(self, record: logging.LogRecord) -> None:
        """Forward ``record``."""
        try:
            message = self.format(record)
            if record.levelno >= logging.ERROR:
                self._logger.error(message)
            elif record.levelno >= logging.WARNING:
                self._logger.warning(message)
            elif record.levelno >= logging.INFO:
                self._logger.info(message)
            else:
                self._logger.debug(message)
        except Exception:   # noqa: B902 - logging must never raise into the caller
            self.handleError(record)


def install_library_logging(nodes: Sequence[Node]) -> Callable[[], None]:
    """Forward the package's Python loggers to ``nodes``' rclpy loggers; return an undo call."""
    routes: Dict[str, RcutilsLogger] = {}
    for node in nodes:
        for name, child in getattr(node, 'LIBRARY_LOGGERS', {}).items():
            routes.setdefault(name, node.get_logger().get_child(child))
    if nodes:
        routes.setdefault(PACKAGE_LOGGER, nodes[0].get_logger())
    installed: List[tuple] = []
    for name, logger in routes.items():
        python_logger = logging.getLogger(name)
        handler = RclpyHandler(logger)
        installed.append((python_logger, handler, python_logger.propagate))
        python_logger.addHandler(handler)
        python_logger.setLevel(LIBRARY_LEVEL)
        python_logger.propagate = False

    def undo() -> None:
        for python_logger, handler, propagate in installed:
            python_logger.removeHandler(handler)
            python_logger.propagate = propagate
    return undo
