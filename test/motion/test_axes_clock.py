"""Simulated axes and clocks used by the streamer tests."""

import pytest

from ppm_driver.motion.axes import AxisInterface, SimulatedAxes
from ppm_driver.motion.clock import SimulatedClock
from ppm_driver.motion.errors import AxisFaultError, InvalidTargetError, SetpointRefusedError


def test_simulated_axes_follow_setpoints_with_lag():
    """Actual positions follow the setpoints, lag_cycles late."""
    axes = SimulatedAxes((0.0, 0.1, 0.2), lag_cycles=1)
    assert isinstance(axes, AxisInterface)
    axes.send_setpoints([1.0, 1.1, 1.2])
    assert axes.actual_positions() == (0.0, 0.1, 0.2)
    axes.send_setpoints([2.0, 2.1, 2.2])
    assert axes.actual_positions() == (1.0, 1.1, 1.2)
    assert axes.history[-1] == (2.0, 2.1, 2.2)


def test_simulated_axes_refuse_bad_setpoints_and_inject_faults():
    """Out-of-limit or NaN setpoints and injected faults raise and change nothing."""
    axes = SimulatedAxes(limits=[(-1.0, 1.0)] * 3)
    with pytest.raises(SetpointRefusedError, match='axis 2'):
        axes.send_setpoints([0.0, 1.5, 0.0])
    with pytest.raises(InvalidTargetError):
        axes.send_setpoints([0.0, float('nan'), 0.0])
    assert axes.sent == 0 and axes.last_setpoint == (0.0, 0.0, 0.0)
    axes.inject_fault(after_setpoints=1, message='following error')
    axes.send_setpoints([0.1, 0.1, 0.1])
    with pytest.raises(AxisFaultError, match='following error'):
        axes.send_setpoints([0.2, 0.2, 0.2])
    assert axes.last_setpoint == (0.1, 0.1, 0.1)


def test_simulated_clock_moves_only_forward_when_told():
    """Simulated time moves only by advance() and sleep_until()."""
    clock = SimulatedClock(1.0)
    assert clock.now() == 1.0
    assert clock.advance(0.5) == 1.5
    clock.sleep_until(1.2)
    assert clock.now() == 1.5
    clock.sleep_until(2.0)
    assert clock.now() == 2.0
    with pytest.raises(ValueError):
        clock.advance(-0.1)
