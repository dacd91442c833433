"""Exceptions of the kinematics layer.

One small tree, like python-can's ``can/exceptions.py``::

    KinematicsError                      base of every error raised by ppm_driver.kinematics
     +-- GeometryError                   bad geometry config (also a ValueError); names the key
     +-- InvalidInputError               NaN/inf, wrong type or shape (also a ValueError)
     +-- UnreachableError                no real solution in the requested mode; names the equation
     |    +-- AssemblyModeError          the configured modes do not give the pose back
     +-- SingularityError                singular configuration: a velocity map does not exist
"""

from typing import Optional, TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from ppm_driver.kinematics.types import AssemblyMode


class KinematicsError(Exception):
    """Base class of every error raised by ppm_driver.kinematics."""


class GeometryError(KinematicsError, ValueError):
    """A geometry configuration is invalid.

    ``key`` is the offending key (dotted path in the YAML, e.g. ``links.l4``) and ``source``
    the file or mapping it came from; both appear in the message.
    """

    def __init__(self, message: str, key: Optional[str] = None,
                 source: Optional[str] = None) -> None:
        self.reason = message
        self.key = key
        self.source = source
        parts = [part for part in (source, key) if part]
        super().__init__(': '.join(parts + [message]))


class InvalidInputError(KinematicsError, ValueError):
    """An input is not finite, has the wrong type or shape, or is inconsistent."""


class UnreachableError(KinematicsError):
    """No real solution exists in the requested mode; the message names the equation."""


class AssemblyModeError(UnreachableError):
    """A pose's joints (configured working mode) lead to another pose in the assembly mode.

    The joints that the inverse kinematics of the configured working mode gives for the pose
    carry the platform, in the configured assembly mode, to a different pose: the requested
    pose belongs to another assembly branch. ``required_mode`` is the assembly mode in which
    those joints give the requested pose back (None if none does); the message names it.
    """

    def __init__(self, message: str, required_mode: Optional['AssemblyMode'] = None) -> None:
        super().__init__(message)
        self.required_mode = required_mode


class SingularityError(KinematicsError):
    """The configuration is singular, so a velocity map (B^-1 or A^-1 of Eq. (18)) is undefined."""
