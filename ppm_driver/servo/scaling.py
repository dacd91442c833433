"""The one place where positions, velocities and accelerations change units.

Positions are metres at the API and drive counts (increments) on the bus.  Velocities and
accelerations are m/s and m/s^2 at the API; on the bus they are in the drive's own unit, which
is not always counts/s: many drives use motor revolutions per minute (the CiA 402 object
0x60A9 "SI unit velocity", e.g. 0x00B44700 = rpm), some a power of ten of counts/s.  Each axis
says its units in servo.yaml (``velocity_unit``, ``acceleration_unit``, with
``counts_per_revolution`` for revolution-based units); the default is counts/s and counts/s^2.
"""

import math
import re
from dataclasses import dataclass
from typing import Optional

from ppm_driver.servo.errors import LimitError, ServoConfigError

#: Range of a CiA 402 INTEGER32 position value [counts].
INT32_MIN = -(1 << 31)
INT32_MAX = (1 << 31) - 1

# CiA 303-2 / CiA 402 SI unit coding of 0x60A9 (bits 24-31 exponent of a power of ten,
# bits 16-23 the position unit, bits 8-15 the time unit).
SI_REVOLUTION = 0xB4
SI_SECOND = 0x03
SI_MINUTE = 0x47

#: Units a drive may use, by name: (base: 'counts' or 'rev', seconds per time unit).
VELOCITY_UNITS = {'counts/s': ('counts', 1.0), 'rev/s': ('rev', 1.0), 'rpm': ('rev', 60.0)}
ACCELERATION_UNITS = {'counts/s^2': ('counts', 1.0), 'rev/s^2': ('rev', 1.0),
                      'rpm/s': ('rev', 60.0)}
_UNIT_TEXT = re.compile(r'^\s*(?:(?P<factor>[0-9.eE+-]+)\s+)?(?P<name>\S+)\s*$')


@dataclass(frozen=True)
class DriveUnit:
    """A velocity or acceleration unit of a drive.

    One unit is ``10**exponent`` counts or motor revolutions per second (or per minute, for
    rpm), and per second once more for accelerations.

    :param name: the unit name, e.g. ``'rpm'`` or ``'counts/s^2'``.
    :param base: ``'counts'`` or ``'rev'`` (motor revolutions, needs counts per revolution).
    :param time_s: seconds in the unit's time base (1 or 60).
    :param exponent: power of ten of one drive unit, e.g. -1 for "0.1 counts/s".
    """

    name: str
    base: str
    time_s: float
    exponent: int = 0

    def counts_per_unit(self, counts_per_revolution: Optional[float]) -> float:
        """Return how many counts/s (or counts/s^2) one drive unit is."""
        per_base = 1.0 if self.base == 'counts' else counts_per_revolution
        if per_base is None:
            raise ServoConfigError(f'unit {self.name} needs counts_per_revolution')
        return per_base * 10.0 ** self.exponent / self.time_s

    def si_velocity_code(self) -> Optional[int]:
        """Return the 0x60A9 value of this velocity unit, None when it has no standard code."""
        if self.base != 'rev':
            return None
        time_code = SI_MINUTE if self.time_s == 60.0 else SI_SECOND
        return ((self.exponent & 0xFF) << 24) | (SI_REVOLUTION << 16) | (time_code << 8)

    def __str__(self) -> str:
        return self.name if not self.exponent else f'{10.0 ** self.exponent:g} {self.name}'


COUNTS_PER_SECOND = DriveUnit('counts/s', 'counts', 1.0)
COUNTS_PER_SECOND_SQUARED = DriveUnit('counts/s^2', 'counts', 1.0)


def parse_drive_unit(text: str, acceleration: bool) -> DriveUnit:
    """Parse ``'rpm'``, ``'0.1 counts/s'``, ``'10 counts/s^2'``...; ServoConfigError if bad.

    The optional leading factor must be a power of ten (the drive's unit prefix).
    """
    table = ACCELERATION_UNITS if acceleration else VELOCITY_UNITS
    match = _UNIT_TEXT.match(text) if isinstance(text, str) else None
    if match is None or match['name'] not in table:
        raise ServoConfigError(f'unit {text!r} is not one of {", ".join(table)} (optionally '
                               f'after a power of ten, e.g. "0.1 {next(iter(table))}")')
    exponent = 0
    if match['factor'] is not None:
        try:
            factor = float(match['factor'])
        except ValueError:
            factor = math.nan
        exponent = round(math.log10(factor)) if factor > 0 else 0
        if not (factor > 0 and math.isclose(10.0 ** exponent, factor, rel_tol=1e-9)):
            raise ServoConfigError(f'unit {text!r}: the factor must be a power of ten')
    base, time_s = table[match['name']]
    return DriveUnit(match['name'], base, time_s, exponent)


def decode_si_velocity(code: int) -> Optional[DriveUnit]:
    """Decode a 0x60A9 value into a revolution-based unit, None for codes we cannot read."""
    exponent = code >> 24
    exponent = exponent - 256 if exponent >= 128 else exponent
    position, time_code = (code >> 16) & 0xFF, (code >> 8) & 0xFF
    if position != SI_REVOLUTION or time_code not in (SI_SECOND, SI_MINUTE):
        return None
    name = 'rpm' if time_code == SI_MINUTE else 'rev/s'
    return DriveUnit(name, 'rev', VELOCITY_UNITS[name][1], exponent)


@dataclass(frozen=True)
class AxisScaling:
    """Linear scaling of one axis: ``counts = direction * counts_per_metre * metres + zero``.

    :param counts_per_metre: encoder counts per metre of slider travel (> 0).
    :param direction: +1 if the drive counts up when the slider moves towards +y, else -1.
    :param velocity_unit: unit of the drive's velocities (0x606C, 0x607F, 0x6099).
    :param acceleration_unit: unit of the drive's accelerations (0x609A, 0x60C5, 0x6085).
    :param counts_per_revolution: encoder counts per motor revolution (revolution units).
    :param zero_counts: drive counts at 0 m: the home offset the master applies itself after
        homing a drive that has no home offset 0x607C (0 otherwise).
    """

    counts_per_metre: float
    direction: int
    velocity_unit: DriveUnit = COUNTS_PER_SECOND
    acceleration_unit: DriveUnit = COUNTS_PER_SECOND_SQUARED
    counts_per_revolution: Optional[float] = None
    zero_counts: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.counts_per_metre) and self.counts_per_metre > 0):
            raise ServoConfigError(
                f'counts_per_metre must be a positive number, got {self.counts_per_metre!r}')
        if self.direction not in (1, -1):
            raise ServoConfigError(f'direction must be +1 or -1, got {self.direction!r}')
        for unit in (self.velocity_unit, self.acceleration_unit):
            unit.counts_per_unit(self.counts_per_revolution)    # raises if it cannot convert

    def position_to_counts(self, metres: float) -> int:
        """Convert a position [m] to drive counts (rounded to the nearest count)."""
        if not math.isfinite(metres):
            raise LimitError(f'position {metres!r} m is not a finite number')
        counts = round(self.direction * self.counts_per_metre * metres) + self.zero_counts
        if not INT32_MIN <= counts <= INT32_MAX:
            raise LimitError(f'{metres!r} m is {counts} counts, outside the 32-bit range')
        return counts

    def counts_to_position(self, counts: int) -> float:
        """Convert drive counts to a position [m]."""
        return self.direction * (counts - self.zero_counts) / self.counts_per_metre

    def magnitude_to_counts(self, metres: float) -> int:
        """Convert an unsigned length (a window [m]) to counts."""
        return abs(self.position_to_counts(metres) - self.zero_counts)

    def speed_to_drive(self, metres_per_second: float) -> int:
        """Convert an unsigned speed [m/s] to the drive's velocity unit (rounded)."""
        return round(abs(metres_per_second) * self.counts_per_metre
                     / self.velocity_unit.counts_per_unit(self.counts_per_revolution))

    def acceleration_to_drive(self, metres_per_second2: float) -> int:
        """Convert an unsigned acceleration [m/s^2] to the drive's acceleration unit."""
        return round(abs(metres_per_second2) * self.counts_per_metre
                     / self.acceleration_unit.counts_per_unit(self.counts_per_revolution))

    def drive_velocity_to_counts(self, value: int) -> float:
        """Convert a velocity actual value (0x606C, in the drive's unit) to counts/s."""
        return value * self.velocity_unit.counts_per_unit(self.counts_per_revolution)

    def counts_to_velocity(self, counts_per_second: float) -> float:
        """Convert counts/s (e.g. differences of positions) to a velocity [m/s]."""
        return self.direction * counts_per_second / self.counts_per_metre

    @property
    def resolution(self) -> float:
        """Size of one count [m]."""
        return 1.0 / self.counts_per_metre


def velocity_unit_refusal(code: int, unit: DriveUnit, where: str) -> Optional[str]:
    """Return why an axis's ``unit`` disagrees with the drive's 0x60A9 ``code``, else None.

    The message says what to write in the servo configuration.  A code that is no
    revolution unit cannot be compared with a counts-based unit and passes.
    """
    reported = decode_si_velocity(code)
    if reported == unit or (reported is None and unit.base == 'counts'):
        return None
    if reported is None:
        return (f'{where}: velocity_unit is {unit}, but the drive reports 0x60A9 (SI unit '
                f'velocity) = 0x{code:08X}, which is not a unit of revolutions: write the '
                f'drive\'s velocity_unit from its manual (counts/s or a power of ten of it)')
    acceleration = 'rpm/s' if reported.name == 'rpm' else 'rev/s^2'
    prefix = '' if not reported.exponent else f'{10.0 ** reported.exponent:g} '
    return (f'{where}: velocity_unit is {unit}, but the drive reports 0x60A9 (SI unit '
            f'velocity) = 0x{code:08X} ({reported}): write velocity_unit: {reported} (with '
            f'acceleration_unit: {prefix}{acceleration} or what the manual says, and '
            f'counts_per_revolution: encoder increments per motor revolution)')
