"""The runner thread: streams at the clock, aborts when setpoints were missed."""

import numpy as np

from ppm_driver.motion.axes import SimulatedAxes
from ppm_driver.motion.clock import SimulatedClock
from ppm_driver.motion.results import ResultCode
from ppm_driver.motion.runner import StreamerRunner

from .motion_fixtures import joints_of
from .streamer_rig import Rig


def wait_for_a_result(rig, runner) -> None:
    """Let the runner thread cycle until the rig has a result (bounded; no wall-time claim)."""
    for _ in range(100000):
        if rig.results:
            return
        runner._thread.join(0.001)


def test_runner_thread_streams_on_a_simulated_clock(sorting):
    """The runner thread loops step() on its clock until shut down (simulated time)."""
    rig = Rig(sorting)
    runner = StreamerRunner(rig.streamer, rig.clock).start()
    try:
        goal = rig.streamer.start(['chute_left'])
        wait_for_a_result(rig, runner)
    finally:
        runner.shutdown()
    assert rig.results and rig.results[-1].goal_id == goal and rig.results[-1].succeeded
    assert runner.errors == []
    assert np.allclose(rig.history[-1], joints_of(sorting, 'chute_left'), atol=1e-12)


class MissingClock(SimulatedClock):
    """A simulated clock that reports ``missed`` cycles once ``axes`` got ``after`` setpoints."""

    def __init__(self, axes: SimulatedAxes, after: int, missed: int) -> None:
        super().__init__()
        self.axes, self.after, self.missed = axes, after, missed

    def take_missed(self) -> int:
        """Report the missed cycles once, at the chosen setpoint."""
        if self.axes.sent < self.after or not self.missed:
            return 0
        missed, self.missed = self.missed, 0
        return missed


def test_runner_aborts_a_moving_goal_when_setpoints_were_missed(sorting):
    """Cycles the drives got no setpoint for: the goal ends, no setpoint after the gap."""
    rig = Rig(sorting)
    clock = MissingClock(rig.axes, after=40, missed=7)
    runner = StreamerRunner(rig.streamer, clock).start()
    try:
        rig.streamer.start(['chute_left'])
        wait_for_a_result(rig, runner)
        sent_at_end = rig.axes.sent
        runner._thread.join(0.05)
    finally:
        runner.shutdown()
    result = rig.results[-1]
    assert result.code is ResultCode.ABORTED and '7 cycle(s)' in result.message
    assert 'held the last setpoint' in result.message
    assert sent_at_end == 40 and rig.axes.sent == sent_at_end
    assert not np.allclose(rig.history[-1], joints_of(sorting, 'chute_left'), atol=1e-3)


def test_runner_ignores_missed_cycles_without_a_goal_in_motion(sorting):
    """A missed cycle while settled or idle costs nothing: the goal still succeeds."""
    rig = Rig(sorting)
    clock = MissingClock(rig.axes, after=0, missed=3)
    runner = StreamerRunner(rig.streamer, clock).start()
    try:
        runner._thread.join(0.05)                 # idle when the clock reports the miss
        rig.streamer.start(['chute_left'])
        wait_for_a_result(rig, runner)
    finally:
        runner.shutdown()
    assert rig.results[-1].succeeded
