"""The bring-up writes: which objects, in which units, which ones a drive must have."""

import dataclasses

import pytest

from ppm_driver.servo import ServoConfigError
from ppm_driver.servo.drive.parameters import (interpolation_period_value, Need, parameter_writes)
from ppm_driver.servo.scaling import parse_drive_unit
from ..servo_values import fixed_servo_config

CONFIG = fixed_servo_config()


def writes_by_object(config=CONFIG, axis=None) -> dict:
    """Return {(index, subindex): value} of one axis's writes."""
    axis = axis or config.axes[0]
    return {(w.obj.index, w.obj.subindex): w.value for w in parameter_writes(axis, config)}


def test_mandatory_required_and_optional_objects() -> None:
    """Only 0x6060 of the writes is mandatory; heartbeats are required; the rest optional."""
    needs = {(w.obj.index, w.obj.subindex): w.obj.need
             for w in parameter_writes(CONFIG.axes[0], CONFIG)}
    assert needs.pop((0x6060, 0)) is Need.MANDATORY
    assert needs.pop((0x1017, 0)) is Need.REQUIRED and needs.pop((0x1016, 1)) is Need.REQUIRED
    assert set(needs.values()) == {Need.OPTIONAL}
    assert {(0x60C5, 0), (0x6066, 0), (0x60C2, 2), (0x607F, 0)} <= set(needs)


def test_values_in_counts_by_default() -> None:
    """counts/s and counts/s^2: 0.5 m/s and 5 m/s^2 at one count per micrometre."""
    values = writes_by_object()
    assert values[(0x607F, 0)] == 500_000 and values[(0x60C5, 0)] == 5_000_000
    assert values[(0x60C2, 1)] == 2 and values[(0x60C2, 2)] == -3
    assert values[(0x1016, 1)] == (127 << 16) | 1000
    assert values[(0x6066, 0)] == 50


def test_values_in_rpm() -> None:
    """Write rpm and rpm/s with 4096 counts per revolution; positions stay counts."""
    axis = dataclasses.replace(CONFIG.axes[0], velocity_unit=parse_drive_unit('rpm', False),
                               acceleration_unit=parse_drive_unit('rpm/s', True),
                               counts_per_revolution=4096.0)
    values = writes_by_object(axis=axis)
    assert values[(0x607F, 0)] == round(500_000 * 60 / 4096)
    assert values[(0x60C5, 0)] == round(5_000_000 * 60 / 4096)
    assert values[(0x607D, 2)] == 800_000 and values[(0x6065, 0)] == 20_000


def test_power_of_ten_units() -> None:
    """0.1 counts/s and 10 counts/s^2 (a factor group like Copley's)."""
    axis = dataclasses.replace(CONFIG.axes[0],
                               velocity_unit=parse_drive_unit('0.1 counts/s', False),
                               acceleration_unit=parse_drive_unit('10 counts/s^2', True))
    values = writes_by_object(axis=axis)
    assert values[(0x607F, 0)] == 5_000_000 and values[(0x60C5, 0)] == 500_000


@pytest.mark.parametrize('cycle, index, value', [(0.002, -3, 2), (0.0005, -4, 5),
                                                 (0.2, -3, 200), (0.0125, -4, 125)])
def test_interpolation_period(cycle: float, index: int, value: int) -> None:
    """0x60C2:01 is the cycle in 10**index s, exactly, 1..255."""
    assert interpolation_period_value(cycle, index) == value


@pytest.mark.parametrize('cycle, index, words', [(0.0005, -3, 'interpolation_time_index: -4'),
                                                 (0.3, -3, '1..255'), (0.00333, -4, '0.1 ms')])
def test_interpolation_period_refused(cycle: float, index: int, words: str) -> None:
    """A cycle 0x60C2 cannot express is refused, saying what to do."""
    with pytest.raises(ServoConfigError, match=words):
        interpolation_period_value(cycle, index)
