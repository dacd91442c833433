"""What a drive reports about its units: 0x60A9/0x60AA and the factor group, read by SDO.

Each object is read only where the drive's EDS has it, and an abort saying the drive lacks it
counts as absent: a drive without any of them is fine (its units then come from the servo
configuration and the manual alone).

The factor group scales what the master sees on the bus.  Position factor (CiA 402) =
position encoder resolution 0x608F (increments per motor revolution) x gear ratio 0x6091
(motor per shaft revolutions) / feed constant 0x6092 (feed per shaft revolution): encoder
increments per position unit of 0x607A/0x6064.  When it is not 1, the master's
``counts_per_metre`` counts the drive's position units, not encoder increments; the velocity
factor 0x6096 and acceleration factor 0x6097 likewise scale ``velocity_unit`` and
``acceleration_unit``.  The master does not change these objects (they describe the drive's
mechanics); it says so at bring-up and in ``ppm-servo status``.
"""

from fractions import Fraction
from typing import TYPE_CHECKING, Dict, List, Optional, Tuple

from ppm_driver import cia402
from ppm_driver.servo.drive.parameters import SKIPPABLE_ABORTS
from ppm_driver.servo.errors import DriveObjectError
from ppm_driver.servo.scaling import decode_si_velocity

if TYPE_CHECKING:   # the drive's own module calls these for its probe
    from ppm_driver.servo.drive.axis import AxisDrive

#: SI unit acceleration (CiA 402).
OD_SI_UNIT_ACCELERATION = 0x60AA
#: The factor group: (index, name) of each object with numerator :01 and divisor :02.
FACTOR_OBJECTS: Tuple[Tuple[int, str], ...] = (
    (0x608F, 'position encoder resolution'), (0x6091, 'gear ratio'),
    (0x6092, 'feed constant'), (0x6096, 'velocity factor'), (0x6097, 'acceleration factor'))


def read_if_present(drive: 'AxisDrive', index: int, subindex: int = 0) -> Optional[int]:
    """Read an object by SDO; None when the EDS or the drive lacks it (other errors raise)."""
    if not drive.in_eds(index, subindex):
        return None
    try:
        return drive.sdo_read(index, subindex)
    except DriveObjectError as exc:
        if exc.abort_code in SKIPPABLE_ABORTS:
            return None
        raise


def read_factor_group(drive: 'AxisDrive') -> Dict[int, Fraction]:
    """Return the factor objects the drive has, by index, as numerator/divisor fractions.

    An object with a zero numerator or divisor (not set) is left out.
    """
    factors: Dict[int, Fraction] = {}
    for index, _ in FACTOR_OBJECTS:
        numerator = read_if_present(drive, index, 1)
        divisor = read_if_present(drive, index, 2)
        if numerator and divisor:
            factors[index] = Fraction(numerator, divisor)
    return factors


def position_factor(factors: Dict[int, Fraction]) -> Optional[Fraction]:
    """Return encoder increments per position unit, None unless 0x608F, 0x6091, 0x6092 are read.

    Without 0x608F the increments per revolution are unknown; 1 is assumed for a missing
    gear ratio or feed constant only when the other two are there.
    """
    if 0x608F not in factors or (0x6091 not in factors and 0x6092 not in factors):
        return None
    return factors[0x608F] * factors.get(0x6091, Fraction(1)) / factors.get(0x6092, Fraction(1))


def factor_notes(factors: Dict[int, Fraction]) -> List[str]:
    """Return one sentence per factor that makes the configured units mean something else."""
    notes = []
    position = position_factor(factors)
    if position is not None and position != 1:
        notes.append(f'its position factor (0x608F x 0x6091 / 0x6092) is {position} encoder '
                     f'increments per position unit: counts_per_metre counts position units '
                     f'of 0x6064/0x607A')
    for index, key in ((0x6096, 'velocity_unit'), (0x6097, 'acceleration_unit')):
        if index in factors and factors[index] != 1:
            notes.append(f'its {dict(FACTOR_OBJECTS)[index]} 0x{index:04X} is '
                         f'{factors[index]}: {key} is scaled by it')
    return notes


def describe_units(drive: 'AxisDrive') -> str:
    """Return what the drive reports about its units, e.g. ``'0x60A9=0x00B44700 (rpm)'``.

    ``''`` when it reports none of 0x60A9, 0x60AA and the factor group.
    """
    parts = []
    velocity = read_if_present(drive, cia402.OD_SI_UNIT_VELOCITY)
    if velocity is not None:
        decoded = decode_si_velocity(velocity)
        parts.append(f'0x60A9=0x{velocity:08X}' + (f' ({decoded})' if decoded else ''))
    acceleration = read_if_present(drive, OD_SI_UNIT_ACCELERATION)
    if acceleration is not None:
        parts.append(f'0x60AA=0x{acceleration:08X}')
    for index, fraction in read_factor_group(drive).items():
        parts.append(f'0x{index:04X}={fraction.numerator}/{fraction.denominator}')
    return ' '.join(parts)
