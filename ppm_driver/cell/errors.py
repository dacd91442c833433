"""Exceptions of the cell layer (motion and servo in one process).

::

    CellError                        base of the layer
      DrivesUnavailableError         no drive system to talk to (bus not open, drives not
                                     enabled, no feedback)
      CellConfigError (ValueError)   the geometry, motion and servo configurations disagree;
                                     the message names the setting

Errors of the layers below (kinematics, motion, servo) are not wrapped.
"""


class CellError(Exception):
    """Base of the errors raised by ppm_driver.cell."""


class DrivesUnavailableError(CellError):
    """The drives cannot be reached (servo_interface not configured, no feedback received)."""


class CellConfigError(CellError, ValueError):
    """The geometry, motion and servo configurations disagree; the message names the setting."""
