"""The one place where positions change between metres and drive counts."""

import math
from dataclasses import dataclass

from ppm_driver.servo.errors import LimitError, ServoConfigError

#: Range of a CiA 402 INTEGER32 position value [counts].
INT32_MIN = -(1 << 31)
INT32_MAX = (1 << 31) - 1


@dataclass(frozen=True)
class AxisScaling:
    """Linear scaling of one axis: ``counts = direction * counts_per_metre * metres``.

    :param counts_per_metre: encoder counts per metre of slider travel (> 0).
    :param direction: +1 if the drive counts up when the slider moves towards +y, else -1.
    """

    counts_per_metre: float
    direction: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.counts_per_metre) and self.counts_per_metre > 0):
            raise ServoConfigError(
                f'counts_per_metre must be a positive number, got {self.counts_per_metre!r}')
        if self.direction not in (1, -1):
            raise ServoConfigError(f'direction must be +1 or -1, got {self.direction!r}')

    def position_to_counts(self, metres: float) -> int:
        """Convert a position [m] to drive counts (rounded to the nearest count)."""
        if not math.isfinite(metres):
            raise LimitError(f'position {metres!r} m is not a finite number')
        counts = round(self.direction * self.counts_per_metre * metres)
        if not INT32_MIN <= counts <= INT32_MAX:
            raise LimitError(f'{metres!r} m is {counts} counts, outside the 32-bit range')
        return counts

    def counts_to_position(self, counts: int) -> float:
        """Convert drive counts to a position [m]."""
        return self.direction * counts / self.counts_per_metre

    def velocity_to_counts(self, metres_per_second: float) -> int:
        """Convert a velocity [m/s] to counts/s (sign follows the direction)."""
        return self.position_to_counts(metres_per_second)

    def counts_to_velocity(self, counts_per_second: int) -> float:
        """Convert counts/s to a velocity [m/s]."""
        return self.counts_to_position(counts_per_second)

    def magnitude_to_counts(self, metres: float) -> int:
        """Convert an unsigned quantity (window, speed [m/s], acceleration [m/s^2]) to counts."""
        return abs(self.position_to_counts(metres))

    @property
    def resolution(self) -> float:
        """Size of one count [m]."""
        return 1.0 / self.counts_per_metre
