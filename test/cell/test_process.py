"""Process-wide settings from the servo configuration: the switch interval."""

import dataclasses
import sys

import pytest

from ppm_driver import servo
from ppm_driver.cell.process import apply_process_settings


@pytest.fixture
def switch_interval():
    """Restore the process's switch interval after the test."""
    before = sys.getswitchinterval()
    yield
    sys.setswitchinterval(before)


@pytest.mark.parametrize('name', ['servo', 'servo_sim'])
def test_the_shipped_configurations_set_half_a_millisecond(name, switch_interval):
    """Both shipped servo configurations give bringup and servo_interface 0.5 ms."""
    sys.setswitchinterval(0.005)
    apply_process_settings(servo.load_servo_config(name))
    assert sys.getswitchinterval() == pytest.approx(0.0005)


def test_zero_leaves_the_switch_interval_alone(switch_interval):
    """python_switch_interval 0 (the default) leaves the process's own value."""
    sys.setswitchinterval(0.0123)
    config = dataclasses.replace(servo.load_servo_config('servo'), python_switch_interval=0.0)
    apply_process_settings(config)
    assert sys.getswitchinterval() == pytest.approx(0.0123)
