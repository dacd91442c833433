"""Metres <-> counts: exact round trips, direction, and refusal of bad values."""

import math

from hypothesis import given, strategies as st
import pytest

from ppm_driver.servo import AxisScaling, LimitError, ServoConfigError
from ppm_driver.servo.scaling import decode_si_velocity, parse_drive_unit, velocity_unit_refusal

COUNTS_PER_METRE = st.floats(min_value=1e3, max_value=1e7)
DIRECTION = st.sampled_from([1, -1])


@given(COUNTS_PER_METRE, DIRECTION, st.integers(min_value=-2_000_000, max_value=2_000_000))
def test_counts_round_trip_exactly(counts_per_metre: float, direction: int, counts: int) -> None:
    """Converting counts -> metres -> counts gives the same count."""
    scaling = AxisScaling(counts_per_metre, direction)
    assert scaling.position_to_counts(scaling.counts_to_position(counts)) == counts


@given(COUNTS_PER_METRE, DIRECTION, st.floats(min_value=-1.0, max_value=1.0))
def test_metres_round_trip_within_half_a_count(counts_per_metre: float, direction: int,
                                               metres: float) -> None:
    """Converting metres -> counts -> metres is off by at most half a count (rounding)."""
    scaling = AxisScaling(counts_per_metre, direction)
    back = scaling.counts_to_position(scaling.position_to_counts(metres))
    assert abs(back - metres) <= 0.5 * scaling.resolution * (1 + 1e-9)


def test_direction_flips_the_sign() -> None:
    """A reversed axis counts down as the slider moves towards +y."""
    forward, reverse = AxisScaling(1e6, 1), AxisScaling(1e6, -1)
    assert forward.position_to_counts(0.25) == 250_000
    assert reverse.position_to_counts(0.25) == -250_000
    assert reverse.counts_to_velocity(-1000) == pytest.approx(0.001)
    assert reverse.magnitude_to_counts(0.005) == 5000


@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf, 3000.0])
def test_unrepresentable_positions_refused(value: float) -> None:
    """Non-finite positions or positions beyond 32-bit counts raise LimitError."""
    with pytest.raises(LimitError):
        AxisScaling(1e6, 1).position_to_counts(value)


@pytest.mark.parametrize('counts_per_metre, direction', [(0.0, 1), (-5.0, 1), (math.nan, 1),
                                                         (1e6, 0), (1e6, 2)])
def test_bad_scaling_refused(counts_per_metre: float, direction: int) -> None:
    """A zero/negative resolution or a direction other than +-1 is a config error."""
    with pytest.raises(ServoConfigError):
        AxisScaling(counts_per_metre, direction)


@pytest.mark.parametrize('text, acceleration, name, exponent', [
    ('counts/s', False, 'counts/s', 0), ('rpm', False, 'rpm', 0),
    ('0.001 rpm', False, 'rpm', -3), ('0.1 counts/s', False, 'counts/s', -1),
    ('10 counts/s^2', True, 'counts/s^2', 1), ('rpm/s', True, 'rpm/s', 0),
    ('rev/s', False, 'rev/s', 0)])
def test_drive_units_parse(text: str, acceleration: bool, name: str, exponent: int) -> None:
    """Unit names with an optional power of ten."""
    unit = parse_drive_unit(text, acceleration)
    assert (unit.name, unit.exponent) == (name, exponent)


@pytest.mark.parametrize('text, acceleration', [('rpm', True), ('rpm/s', False),
                                                ('2 rpm', False), ('-1 rpm', False),
                                                ('', False), ('mm/s', False)])
def test_bad_drive_units_refused(text: str, acceleration: bool) -> None:
    """Wrong kind, a factor that is not a power of ten, unknown names."""
    with pytest.raises(ServoConfigError):
        parse_drive_unit(text, acceleration)


def test_velocity_conversions_in_rpm() -> None:
    """0.5 m/s at 1 count/um and 4096 counts/rev is 7324 rpm; 0x606C back to m/s."""
    scaling = AxisScaling(1e6, -1, parse_drive_unit('rpm', False),
                          parse_drive_unit('rpm/s', True), 4096.0)
    assert scaling.speed_to_drive(0.5) == round(500_000 * 60 / 4096)
    assert scaling.acceleration_to_drive(-5.0) == round(5_000_000 * 60 / 4096)
    assert scaling.counts_to_velocity(scaling.drive_velocity_to_counts(60)) == \
        pytest.approx(-0.004096)
    with pytest.raises(ServoConfigError, match='counts_per_revolution'):
        AxisScaling(1e6, 1, parse_drive_unit('rpm', False))


def test_si_unit_velocity_codes() -> None:
    """0x60A9: 0x00B44700 is rpm, 0xFDB44700 milli-rpm; unknown codes are None."""
    assert decode_si_velocity(0x00B44700) == parse_drive_unit('rpm', False)
    assert decode_si_velocity(0xFDB44700) == parse_drive_unit('0.001 rpm', False)
    assert decode_si_velocity(0x00B40300) == parse_drive_unit('rev/s', False)
    assert decode_si_velocity(0x00010300) is None                 # m/s: not ours
    assert parse_drive_unit('0.001 rpm', False).si_velocity_code() == 0xFDB44700
    assert parse_drive_unit('counts/s', False).si_velocity_code() is None


def test_a_velocity_unit_mismatch_says_what_to_write() -> None:
    """0x60A9 = rpm or 0.001 rpm against counts/s: the message names the unit to write."""
    counts = parse_drive_unit('counts/s', False)
    message = velocity_unit_refusal(0x00B44700, counts, 'y1')
    assert message is not None and 'write velocity_unit: rpm' in message
    milli = velocity_unit_refusal(0xFDB44700, counts, 'y1')
    assert milli is not None and 'write velocity_unit: 0.001 rpm' in milli
    assert 'acceleration_unit: 0.001 rpm/s' in milli
    assert velocity_unit_refusal(0x00B44700, parse_drive_unit('rpm', False), 'y1') is None
    assert velocity_unit_refusal(0, counts, 'y1') is None      # no revolution code: unchecked
    refused = velocity_unit_refusal(0, parse_drive_unit('rpm', False), 'y1')
    assert refused is not None and 'not a unit of revolutions' in refused
