"""Drive a TrajectoryStreamer: a test loop on a clock, or a thread at the control rate."""

import threading
from typing import List, Optional

from ppm_driver.motion.clock import Clock, MonotonicClock
from ppm_driver.motion.errors import MotionError
from ppm_driver.motion.results import MotionResult, StreamerState
from ppm_driver.motion.streamer import TrajectoryStreamer

#: States in which every cycle's setpoint is part of a motion (a missed one is a hold).
STREAMING_STATES = frozenset({StreamerState.MOVING, StreamerState.PAUSING,
                              StreamerState.STOPPING})


def run_until_idle(streamer: TrajectoryStreamer, clock: Clock,
                   max_duration: float = 3600.0) -> Optional[MotionResult]:
    """Step ``streamer`` at its rate on ``clock`` until no goal is active; return the result.

    With a :class:`SimulatedClock` this takes no wall time. Raises :class:`MotionError` if the
    goal is still active after ``max_duration`` [s] of clock time.
    """
    dt = streamer.planner.config.cycle_time
    deadline = clock.now() + max_duration
    due = clock.now()
    while streamer.active_goal_id is not None and streamer.state is not StreamerState.PAUSED:
        if clock.now() > deadline:
            raise MotionError(f'goal still active after {max_duration} s')
        streamer.step(clock.now())
        due += dt
        clock.sleep_until(due)
    return streamer.last_result


class StreamerRunner:
    """Calls :meth:`TrajectoryStreamer.step` at the control rate from a thread (real clock).

    ``errors`` collects exceptions raised by the axes (the goal has already ended as
    ``AXIS_FAULT``); the loop keeps running until :meth:`shutdown`.  When the clock reports
    cycles the drives got no setpoint for (it streams ahead and this thread ran later than
    that), a goal in motion is aborted: the drives held the last setpoint meanwhile, and
    resuming the motion from there would ask them to jump to its speed.
    """

    def __init__(self, streamer: TrajectoryStreamer, clock: Optional[Clock] = None):
        self.streamer = streamer
        self.clock = clock or MonotonicClock()
        self.errors: List[BaseException] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='ppm-streamer', daemon=True)

    def start(self) -> 'StreamerRunner':
        """Start the thread; return self."""
        self._thread.start()
        return self

    def shutdown(self, timeout: float = 1.0) -> None:
        """Stop the loop and wait up to ``timeout`` [s] for the thread."""
        self._stop.set()
        self._thread.join(timeout)

    def _loop(self) -> None:
        dt = self.streamer.planner.config.cycle_time
        due = self.clock.now()
        while not self._stop.is_set():
            try:
                self.streamer.step(self.clock.now())
            except Exception as error:  # noqa: B902 - the axes' own faults, kept for the caller
                self.errors.append(error)
            due += dt
            now = self.clock.now()
            if now > due + dt:
                due = now
            self.clock.sleep_until(due)
            missed = self.clock.take_missed()
            if missed and self.streamer.state in STREAMING_STATES:
                self.streamer.abort(
                    f'setpoint stream interrupted: {missed} cycle(s) ({missed * dt * 1e3:.0f} '
                    f'ms) got no setpoint because this process ran late; the drives held the '
                    f'last setpoint (the goal does not jump ahead)')
