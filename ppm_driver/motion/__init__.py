"""Jerk-limited trajectory planning and streaming for the three sliders (no ROS).

Layers: uses ``ppm_driver.kinematics`` and ``ruckig``; reaches the drives only through
:class:`AxisInterface` (``servo.DriveSystem`` satisfies it; the cell's hub, which knows the
setpoint its positions answer, satisfies :class:`SyncAlignedAxes`), never imports the servo
layer.

* :class:`Planner` plans chained Ruckig segments (joint or Cartesian space) and checks every
  control cycle of them with the guards (:mod:`ppm_driver.motion.guards`).
* :class:`TrajectoryStreamer` streams a checked plan, one setpoint per :meth:`step`, with
  preemption, pause/resume, stop, abort and speed scaling (``streamer``); one control cycle
  (``execution``), the stops (``stopping``, :class:`StopMode`) and the path and goal
  tolerances (``tolerances``) have modules of their own.
* :class:`StreamerRunner` drives it from a thread at the control rate (real clock);
  :func:`run_until_idle` drives it on a :class:`SimulatedClock`.
"""

from ppm_driver.motion.axes import AxisInterface, SimulatedAxes, SyncAlignedAxes
from ppm_driver.motion.clock import Clock, MonotonicClock, SimulatedClock
from ppm_driver.motion.config import (
    Limits, load_motion_config, MotionConfig, SingularityPolicy, Tolerances)
from ppm_driver.motion.errors import (
    AxisFaultError, GoalToleranceError, GuardTripError, InvalidTargetError, MotionConfigError,
    MotionError, PlanRejectedError, RuckigError, SetpointRefusedError)
from ppm_driver.motion.generator import JerkLimitedGenerator, MotionState
from ppm_driver.motion.guards import GuardReport, Violation, ViolationKind
from ppm_driver.motion.position_limits import PositionLimits
from ppm_driver.motion.plan import Plan, Segment, Waypoint
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.spaces import MotionSpace
from ppm_driver.motion.results import (
    Feedback, MotionResult, ResultCode, StreamerState, StreamerStats)
from ppm_driver.motion.runner import run_until_idle, StreamerRunner
from ppm_driver.motion.stopping import StopMode
from ppm_driver.motion.streamer import TrajectoryStreamer

__all__ = [
    'AxisFaultError', 'AxisInterface', 'Clock', 'Feedback', 'GoalToleranceError',
    'GuardReport', 'GuardTripError', 'InvalidTargetError', 'JerkLimitedGenerator', 'Limits',
    'load_motion_config', 'MonotonicClock', 'MotionConfig', 'MotionConfigError', 'MotionError',
    'MotionResult', 'MotionSpace', 'MotionState', 'Plan', 'Planner', 'PlanRejectedError',
    'PositionLimits', 'ResultCode', 'RuckigError', 'run_until_idle', 'Segment',
    'SetpointRefusedError', 'SimulatedAxes', 'SimulatedClock', 'SingularityPolicy',
    'StopMode', 'StreamerRunner', 'StreamerState', 'StreamerStats', 'SyncAlignedAxes',
    'Tolerances', 'TrajectoryStreamer',
    'Violation', 'ViolationKind', 'Waypoint',
]
