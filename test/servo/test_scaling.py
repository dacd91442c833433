"""Metres <-> counts: exact round trips, direction, and refusal of bad values."""

import math

from hypothesis import given, strategies as st
import pytest

from ppm_driver.servo import AxisScaling, LimitError, ServoConfigError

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
