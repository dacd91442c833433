"""Exceptions of the ROS 2 node layer.

::

    NodeError                      base of the layer
      ParameterError (ValueError)  a parameter (or parameter file) is invalid; message names it
      GoalError (ValueError)       a MoveTo goal or JointTrajectory is malformed; nothing planned
      StartupError                 the node cannot start (e.g. its name is served elsewhere)

The drives being out of reach is the cell layer's :class:`DrivesUnavailableError` (a
``ppm_driver.cell.CellError``, raised by the in-process hub and by the topic interface alike),
presented here as the node layer's name for it.

Errors of the libraries below (kinematics, motion, servo) are not wrapped: a node catches the
library's own base exception where a request may fail and answers with its message.
"""

from ppm_driver.cell.errors import DrivesUnavailableError

__all__ = ['DrivesUnavailableError', 'GoalError', 'NodeError', 'ParameterError',
           'StartupError']


class NodeError(Exception):
    """Base of the errors raised by ppm_driver.nodes."""


class ParameterError(NodeError, ValueError):
    """A parameter value or parameter file is invalid; the message names the parameter."""


class GoalError(NodeError, ValueError):
    """A MoveTo goal or a JointTrajectory is malformed; nothing was planned or moved."""


class StartupError(NodeError):
    """The node cannot start (e.g. another process already serves its name)."""
