"""SDO probe of one drive (``ppm-servo status``): reads, never writes, never needs an option.

Device type, statusword, mode display and position actual value are read from every drive
(CiA 402 makes them mandatory); the error code 0x603F and what the drive says about its units
(0x60A9, 0x60AA, the factor group, see :mod:`.drive_units`) only where the drive's EDS has
them, so a drive without them is reported, not "not reachable".
"""

from typing import TYPE_CHECKING

from ppm_driver import cia402
from ppm_driver.servo.drive.drive_units import (describe_units, factor_notes, read_factor_group,
                                                read_if_present)
from ppm_driver.servo.errors import ServoError
from ppm_driver.servo.status import DriveProbe

if TYPE_CHECKING:   # the drive's own probe() calls this
    from ppm_driver.servo.drive.axis import AxisDrive


def probe_drive(drive: 'AxisDrive') -> DriveProbe:
    """Read what ``ppm-servo status`` shows of one drive; ``reachable`` False on a failure."""
    try:
        device_type = drive.sdo_read(cia402.OD_DEVICE_TYPE)
        statusword = drive.sdo_read(cia402.OD_STATUSWORD)
        return DriveProbe(
            name=drive.name, node_id=drive.node_id, reachable=True,
            error=None if device_type & 0xFFFF == cia402.DEVICE_PROFILE_402
            else f'device type 0x{device_type:08X} is not CiA 402',
            device_type=device_type, statusword=statusword,
            state=cia402.state_from_statusword(statusword).value,
            mode=drive.sdo_read(cia402.OD_MODES_OF_OPERATION_DISPLAY),
            position=drive.scaling.counts_to_position(
                drive.sdo_read(cia402.OD_POSITION_ACTUAL_VALUE)),
            error_code=read_if_present(drive, cia402.OD_ERROR_CODE),
            units=describe_units(drive),
            unit_notes=tuple(factor_notes(read_factor_group(drive))))
    except ServoError as exc:
        return DriveProbe(name=drive.name, node_id=drive.node_id, reachable=False,
                          error=str(exc))
