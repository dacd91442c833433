"""Exceptions of the motion layer (one small tree, like python-can's ``can/exceptions.py``).

::

    MotionError                      base of the layer
     +-- MotionConfigError           bad motion config (also a ValueError); message names the key
     +-- InvalidTargetError          bad target or command (also a ValueError); nothing changed
     +-- PlanRejectedError           a guard refused the planned trajectory before any motion
     +-- GuardTripError              a guard tripped during motion; the axes were brought to rest
     +-- RuckigError                 Ruckig returned a negative result; carries its name
     +-- GoalToleranceError          the goal was not reached within the goal time tolerance
     +-- SetpointRefusedError        the drives refused a setpoint (raised by an AxisInterface)
     +-- AxisFaultError              a simulated drive fault (SimulatedAxes)

Faults raised by the :class:`~ppm_driver.motion.axes.AxisInterface` (for the real drives the
servo layer's ``DriveFaultError``, ``BusError``) are not wrapped: the streamer records them in
its result and re-raises them unchanged. A refused setpoint is different: the adapter between
the layers (the ROS node) translates the servo layer's ``LimitError`` into
:class:`SetpointRefusedError`, and the streamer stops jerk-limited and ends the goal with
``ResultCode.SETPOINT_REFUSED``.
"""

from typing import Optional, Sequence


class MotionError(Exception):
    """Base class of every error raised by ``ppm_driver.motion``."""


class MotionConfigError(MotionError, ValueError):
    """The motion configuration is invalid; the message names the offending key."""


class InvalidTargetError(MotionError, ValueError):
    """A target or command is malformed (NaN, wrong shape, unknown name, bad scaling)."""


class PlanRejectedError(MotionError):
    """The planned trajectory failed a guard before motion started; nothing was sent.

    :param reason: human-readable reason of the first violation in time.
    :param first_violation_time: time [s] from the start of the plan of the first violation.
    :param report: the full :class:`~ppm_driver.motion.guards.GuardReport` (may be ``None``).
    """

    def __init__(self, reason: str, first_violation_time: Optional[float], report=None):
        when = '' if first_violation_time is None else f' at t={first_violation_time:.4f} s'
        super().__init__(f'plan rejected{when}: {reason}')
        self.reason = reason
        self.first_violation_time = first_violation_time
        self.report = report


class GuardTripError(MotionError):
    """A guard tripped during motion; the axes were brought to rest with a jerk-limited stop.

    :param reason: why the guard tripped.
    :param time: time [s] from the start of the motion at which it tripped.
    :param joints: commanded slider positions [m] at the trip.
    """

    def __init__(self, reason: str, time: float, joints: Sequence[float]):
        where = ', '.join(f'{value:.6f}' for value in joints)
        super().__init__(f'guard tripped at t={time:.4f} s, joints=({where}) m: {reason}')
        self.reason = reason
        self.time = time
        self.joints = tuple(joints)


class RuckigError(MotionError):
    """Ruckig returned a negative ``ruckig.Result``; ``result_name`` is its enum name.

    Examples of names: ``ErrorInvalidInput``, ``ErrorExecutionTimeCalculation``,
    ``ErrorSynchronizationCalculation``, ``ErrorPositionalLimits``, ``Error``.
    """

    def __init__(self, result_name: str, detail: str = ''):
        suffix = f': {detail}' if detail else ''
        super().__init__(f'Ruckig returned {result_name}{suffix}')
        self.result_name = result_name
        self.detail = detail


class GoalToleranceError(MotionError):
    """The final setpoint was sent but the axes did not settle within the goal tolerances."""


class SetpointRefusedError(MotionError):
    """The drives refused a setpoint (e.g. outside their software limits); it was not applied.

    An :meth:`AxisInterface.send_setpoints` raises it; the streamer then stops jerk-limited
    from the last accepted setpoint and ends the goal as ``SETPOINT_REFUSED`` (its message
    starts with "setpoint refused").
    """


class AxisFaultError(MotionError):
    """A simulated drive fault raised by :class:`~ppm_driver.motion.axes.SimulatedAxes`.

    Stands in for the servo layer's ``DriveFaultError`` in tests; like it, the streamer passes
    it through unchanged.
    """
