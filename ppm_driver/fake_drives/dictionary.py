"""What a fake drive's object dictionary answers and refuses, as its profile says.

The values the model starts with (:func:`model_defaults`); live values (statusword,
positions, velocity in the profile's unit, mode display, error code); objects the profile
lacks (SDO abort 0x06020000) or fixes (0x06010002); the limits of the object dictionary
(``LowLimit``/``HighLimit``: 0x06090031 above, 0x06090032 below, as CiA 301 codes them); and
CiA 301's rules for PDO parameters on strict profiles: factory PDOs valid at boot, mapping
only while the PDO is invalid and the mapping count 0, no COB-ID change while valid, nothing
in NMT OPERATIONAL (0x08000022), and, on a profile without remote request support, no TPDO
that allows them.  Objects a vendor's file lacks, and its read-only objects, are refused by
canopen's SDO server itself (0x06020000, 0x06010002); the velocity unit 0x60A9 of such a
drive is the file's (another value: 0x06090030).
"""

import struct
from typing import Dict, Optional, Tuple

import canopen
from canopen.sdo import SdoAbortedError

from ppm_driver import cia402

from ppm_driver.fake_drives.model import (ACCELERATION_PARAMETERS, PARAMETERS,
                                          VELOCITY_PARAMETERS, DriveModel)
from ppm_driver.fake_drives.profiles import DriveProfile

# SDO abort codes (CiA 301).
ABORT_OBJECT_DOES_NOT_EXIST = 0x06020000
ABORT_READ_ONLY = 0x06010002
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_TOO_HIGH = 0x06090031
ABORT_VALUE_TOO_LOW = 0x06090032
ABORT_DEVICE_STATE = 0x08000022
ABORT_CANNOT_MAP = 0x06040041
ABORT_PDO_TOO_LONG = 0x06040042

# PDO parameter objects (CiA 301).
RPDO_COMMUNICATION, RPDO_MAPPING = 0x1400, 0x1600
TPDO_COMMUNICATION, TPDO_MAPPING = 0x1800, 0x1A00
PDO_NOT_VALID, RTR_NOT_ALLOWED = 1 << 31, 1 << 30
_OPERATIONAL = 'OPERATIONAL'


class ObjectRules:
    """The object dictionary of one fake drive as its profile shapes it.

    :param node: the drive's canopen LocalNode (its SDO server's store).
    :param profile: the profile.
    :param model: the drive's model, for live values.
    """

    def __init__(self, node: canopen.LocalNode, profile: DriveProfile,
                 model: DriveModel) -> None:
        self.node = node
        self.profile = profile
        self.model = model

    def check_write(self, index: int, subindex: int, value: int,
                    od: Optional[canopen.objectdictionary.ODVariable] = None) -> None:
        """Raise SdoAbortedError for a write the drive refuses (``od``: for its limits)."""
        profile = self.profile
        if index in profile.absent_objects or (
                index == cia402.OD_SI_UNIT_VELOCITY and profile.si_unit_velocity is None):
            raise SdoAbortedError(ABORT_OBJECT_DOES_NOT_EXIST)
        if profile.file_dictionary:
            if index == cia402.OD_SI_UNIT_VELOCITY and value != profile.si_unit_velocity:
                raise SdoAbortedError(ABORT_VALUE_RANGE)     # the fake's unit is the file's
        elif (index, subindex) in profile.read_only_values \
                or index == cia402.OD_SI_UNIT_VELOCITY:
            raise SdoAbortedError(ABORT_READ_ONLY)
        if od is not None and isinstance(value, int):
            if od.max is not None and value > od.max:
                raise SdoAbortedError(ABORT_VALUE_TOO_HIGH)
            if od.min is not None and value < od.min:
                raise SdoAbortedError(ABORT_VALUE_TOO_LOW)
        if 0x1400 <= index <= 0x1BFF and profile.strict_pdo_rules:
            self._check_pdo_write(index, subindex, value)

    def take_write(self, index: int, subindex: int, value: int, now: float,
                   od: Optional[canopen.objectdictionary.ODVariable] = None) -> None:
        """Check an SDO write and take it into the model at ``now`` [s, monotonic].

        Raises SdoAbortedError for a refused write (before the SDO server stores it).  PDO
        parameters are only checked here: the drive takes them at NMT start.
        """
        self.check_write(index, subindex, value, od)
        model = self.model
        if index == cia402.OD_CONTROLWORD:
            model.apply_controlword(value, now)
        elif index == cia402.OD_TARGET_POSITION:
            model.target = value
        else:
            try:
                if index == cia402.OD_MODES_OF_OPERATION:
                    model.set_mode(value, now)
                else:
                    model.set_param(index, subindex, value)
            except ValueError:
                raise SdoAbortedError(ABORT_VALUE_RANGE) from None

    def read(self, index: int, subindex: int) -> Optional[int]:
        """Return the value an SDO read gets, None for the store's; SdoAbortedError if absent."""
        profile = self.profile
        if index in profile.absent_objects:
            raise SdoAbortedError(ABORT_OBJECT_DOES_NOT_EXIST)
        if index == cia402.OD_SI_UNIT_VELOCITY and not profile.file_dictionary:
            if profile.si_unit_velocity is None:
                raise SdoAbortedError(ABORT_OBJECT_DOES_NOT_EXIST)
            return profile.si_unit_velocity
        if (index, subindex) in profile.read_only_values:
            return profile.read_only_values[(index, subindex)]
        return self.live_value(index)

    def live_value(self, index: int) -> Optional[int]:
        """Return the live value of a process object, None for the others."""
        model = self.model
        if index == cia402.OD_STATUSWORD:
            return model.statusword()
        if index == cia402.OD_POSITION_ACTUAL_VALUE:
            return model.position_actual()
        if index == cia402.OD_VELOCITY_ACTUAL_VALUE:
            return model.velocity_actual()
        if index == cia402.OD_FOLLOWING_ERROR_ACTUAL_VALUE:
            return model.target - model.position_actual()
        if index == cia402.OD_MODES_OF_OPERATION_DISPLAY:
            return int(model.mode)
        if index == 0x6062:   # position demand value
            return model.target
        if index == cia402.OD_ERROR_CODE:
            return model.error_code
        if index == cia402.OD_ERROR_REGISTER:
            return model.error_register
        if index == cia402.OD_CONTROLWORD:
            return model.controlword
        if index == cia402.OD_SUPPORTED_DRIVE_MODES:
            return model.supported_modes_bits()
        return None

    def write_factory_pdos(self) -> None:
        """Restore the factory PDOs of a strict drive: RPDO1 = controlword, TPDO1 = statusword.

        The TPDO allows remote requests unless the profile refuses them (bit 30).
        """
        if not self.profile.factory_pdos:
            return
        store = self.node.data_store
        for communication, mapping, cob_id, index in (
                (RPDO_COMMUNICATION, RPDO_MAPPING, 0x200 + self.node.id,
                 cia402.OD_CONTROLWORD),
                (TPDO_COMMUNICATION, TPDO_MAPPING, 0x180 + self.node.id | (
                    RTR_NOT_ALLOWED if self.profile.tpdo_rtr_refused else 0),
                 cia402.OD_STATUSWORD)):
            store[communication] = {1: struct.pack('<L', cob_id), 2: bytes([255])}
            store[mapping] = {0: bytes([1]), 1: struct.pack('<L', index << 16 | 16)}

    def _check_pdo_write(self, index: int, subindex: int, value: int) -> None:
        """Enforce CiA 301's rules for PDO parameters, where the profile is strict about them."""
        profile = self.profile
        if self.node.nmt.state == _OPERATIONAL:
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        is_mapping = index >= 0x1600 and not 0x1800 <= index < 0x1A00
        communication = index - 0x200 if is_mapping else index
        cob_id = self._stored(communication, 1)
        valid = cob_id is not None and not cob_id & PDO_NOT_VALID
        if is_mapping:
            if valid:
                raise SdoAbortedError(ABORT_DEVICE_STATE)     # mapping while the PDO exists
            count = self._stored(index, 0) or 0
            if subindex and count:
                raise SdoAbortedError(ABORT_DEVICE_STATE)     # entries while mapping enabled
            if subindex == 0 and value:
                self._check_mapping(index, value)
            return
        if subindex != 1:
            return
        new_valid = not value & PDO_NOT_VALID
        if valid and new_valid and (value ^ cob_id) & 0x3FFFFFFF:
            raise SdoAbortedError(ABORT_VALUE_RANGE)          # COB-ID change while valid
        if index >= TPDO_COMMUNICATION and profile.tpdo_rtr_refused and new_valid \
                and not value & RTR_NOT_ALLOWED:
            raise SdoAbortedError(ABORT_VALUE_RANGE)          # remote requests not supported

    def _check_mapping(self, index: int, count: int) -> None:
        bits = 0
        for sub in range(1, count + 1):
            entry = self._stored(index, sub) or 0
            mapped = entry >> 16
            if mapped not in self.node.object_dictionary or mapped in self.profile.absent_objects:
                raise SdoAbortedError(ABORT_CANNOT_MAP)
            bits += entry & 0xFF
        if bits > 64:
            raise SdoAbortedError(ABORT_PDO_TOO_LONG)         # PDO length exceeded

    def _stored(self, index: int, subindex: int) -> Optional[int]:
        """Return an unsigned value from the SDO server's store (or the EDS default)."""
        try:
            raw = self.node.get_data(index, subindex)
        except SdoAbortedError:
            return None
        return int.from_bytes(raw, 'little')


def model_defaults(od: canopen.ObjectDictionary,
                   profile: DriveProfile) -> Dict[Tuple[int, int], Optional[int]]:
    """Return the value each model parameter starts with, in the drive's units.

    None where the drive lacks the object or has no value for it (the model's neutral value
    then).  The shipped dictionary gives velocities and accelerations in counts/s and
    counts/s^2, converted to the profile's units; a vendor's file gives them in its own.
    """
    defaults: Dict[Tuple[int, int], Optional[int]] = {}
    for index, sub in PARAMETERS:
        value = None
        if index in od and index not in profile.absent_objects:
            entry = od[index]
            variable = entry if isinstance(entry, canopen.objectdictionary.ODVariable) \
                else entry.get(sub)
            if variable is not None:
                value = variable.value if variable.value is not None else variable.default
        if isinstance(value, int) and not profile.file_dictionary:
            if (index, sub) in VELOCITY_PARAMETERS:
                value = round(value / profile.counts_per_velocity_unit)
            elif (index, sub) in ACCELERATION_PARAMETERS:
                value = round(value / profile.counts_per_acceleration_unit)
        defaults[(index, sub)] = value if isinstance(value, int) else None
    return defaults
