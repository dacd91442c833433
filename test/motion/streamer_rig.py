"""The streamer test rig: a streamer on simulated axes and clock, and checks of its setpoints."""

import numpy as np

from ppm_driver.motion.axes import SimulatedAxes
from ppm_driver.motion.clock import SimulatedClock
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.runner import run_until_idle
from ppm_driver.motion.streamer import TrajectoryStreamer

from .motion_fixtures import assert_within_joint_limits, config, joints_of, rates


class Rig:
    """A streamer on simulated axes and a simulated clock, collecting feedback and results."""

    def __init__(self, geometry, motion=None, start='pick', **axes_options):
        self.geometry = geometry
        self.config = motion or config()
        self.planner = Planner(geometry, self.config)
        self.axes = SimulatedAxes(joints_of(geometry, start), **axes_options)
        self.clock = SimulatedClock()
        self.feedback = []
        self.results = []
        self.streamer = TrajectoryStreamer(self.planner, self.axes,
                                           on_feedback=self.feedback.append,
                                           on_result=self.results.append)

    def cycles(self, count):
        """Run ``count`` control cycles."""
        for _ in range(count):
            self.streamer.step(self.clock.now())
            self.clock.advance(self.config.cycle_time)

    def finish(self):
        """Run until no goal is active; return the last result."""
        return run_until_idle(self.streamer, self.clock, max_duration=30.0)

    @property
    def history(self):
        """Return every setpoint sent (first row: the start position)."""
        return np.array(self.axes.history)


def assert_at_rest(rig):
    """Assert the setpoints came to rest (last mean velocity of order j dt^2)."""
    velocity, _, _ = rates(rig.history, rig.config.cycle_time)
    bound = max(rig.config.joint_limits.max_jerk) * rig.config.cycle_time ** 2
    assert np.all(np.abs(velocity[-1]) <= bound)
    assert np.all(np.abs(velocity[-1]) < 0.01 * np.max(np.abs(velocity), axis=0) + 1e-12)


def assert_continuous(rig, jerk_slack=1e-6):
    """Positions, velocities and accelerations of the setpoints stay within the limits."""
    assert_within_joint_limits(rig.history, rig.config, jerk_slack=jerk_slack)
    velocity, acceleration, _ = rates(rig.history, rig.config.cycle_time)
    limits = rig.config.joint_limits
    # Bounded acceleration and jerk mean no jump in velocity or acceleration between cycles.
    assert np.max(np.abs(np.diff(velocity, axis=0))) <= \
        max(limits.max_acceleration) * rig.config.cycle_time * (1 + 1e-6)
    assert np.max(np.abs(np.diff(acceleration, axis=0))) <= \
        max(limits.max_jerk) * rig.config.cycle_time * (1 + jerk_slack)
