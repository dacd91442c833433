"""What the streamer reports: its state, how a goal ended, per-cycle feedback, counters."""

import dataclasses
import enum
from typing import Optional, Tuple

from ppm_driver.kinematics import SingularityMargins


class StreamerState(enum.Enum):
    """What the streamer is doing."""

    IDLE = 'idle'            # no goal; nothing is sent
    MOVING = 'moving'        # executing the plan
    SETTLING = 'settling'    # plan sent; waiting for the goal tolerance
    STOPPING = 'stopping'    # jerk-limited stop (cancel, guard trip, Ruckig error)
    PAUSING = 'pausing'      # jerk-limited stop, the rest of the goal kept
    PAUSED = 'paused'        # at rest, resume() continues the goal


class ResultCode(enum.Enum):
    """How a goal ended (joint_trajectory_controller's error codes, plus the guards')."""

    SUCCEEDED = 'succeeded'
    CANCELED = 'canceled'                    # stop(): decelerated to rest
    PREEMPTED = 'preempted'                  # a new goal replaced it while moving
    ABORTED = 'aborted'                      # abort(): streaming ended at once
    GUARD_TRIPPED = 'guard_tripped'
    PATH_TOLERANCE_VIOLATED = 'path_tolerance_violated'
    GOAL_TOLERANCE_VIOLATED = 'goal_tolerance_violated'
    RUCKIG_ERROR = 'ruckig_error'
    AXIS_FAULT = 'axis_fault'
    SETPOINT_REFUSED = 'setpoint_refused'     # the drives refused a setpoint; stopped


@dataclasses.dataclass(frozen=True)
class Feedback:
    """Feedback of one cycle (times [s], positions [m], pose [m, m, rad])."""

    goal_id: int
    state: StreamerState
    cycle: int
    time_from_start: float
    time_remaining: float
    progress: float
    waypoint_index: int
    desired_joints: Tuple[float, float, float]
    actual_joints: Tuple[float, float, float]
    joint_error: Tuple[float, float, float]
    desired_pose: Optional[Tuple[float, float, float]]
    margins: Optional[SingularityMargins]
    singularity_level: str
    speed_scaling: float


@dataclasses.dataclass(frozen=True)
class MotionResult:
    """Outcome of one goal; ``error`` is the exception behind a failure (None on success)."""

    goal_id: int
    code: ResultCode
    message: str
    time_from_start: float
    joints: Tuple[float, float, float]
    error: Optional[BaseException] = None

    @property
    def succeeded(self) -> bool:
        """Return True if the goal was reached within its tolerances."""
        return self.code is ResultCode.SUCCEEDED


@dataclasses.dataclass
class StreamerStats:
    """Counters since construction."""

    cycles: int = 0
    late_cycles: int = 0
    setpoints_sent: int = 0
    setpoints_refused: int = 0
