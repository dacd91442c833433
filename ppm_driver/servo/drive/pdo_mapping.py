"""PDO mapping of one drive by the CiA 301 procedure, with every SDO write named.

The master maps (all synchronous, transmission type 1):

* RPDO1 = controlword 0x6040 + target position 0x607A (COB-ID 0x200 + node ID);
* TPDO1 = statusword 0x6041 + position actual value 0x6064 (0x180 + node ID);
* TPDO2 = velocity actual value 0x606C (0x280 + node ID), unless ``velocity_pdo: false``;

and makes every other PDO invalid.  A PDO whose configuration on the drive already is the
wanted one is left alone (fixed-mapping drives, or a drive configured before).  Otherwise it
follows CiA 301's order, which strict drives insist on: make the PDO invalid (COB-ID bit 31),
set the transmission type, clear the mapping (sub-index 0 = 0), write the entries, set the
number of entries, make the PDO valid again.  TPDO COB-IDs are written with bit 30 set (no
remote transmission request), which some drives require.  The drive must be in NMT
pre-operational: many refuse PDO configuration in operational (abort 0x08000022).
"""

from dataclasses import dataclass
from typing import Dict, Tuple

from ppm_driver import cia402
from ppm_driver.cia402.pdo import pdo_packer
from ppm_driver.servo.drive.axis import COB_RPDO1, COB_TPDO1, COB_TPDO2, AxisDrive
from ppm_driver.servo.errors import DriveObjectError
from ppm_driver.servo.drive.parameters import ABORT_OBJECT_DOES_NOT_EXIST

#: PDO transmission type 1: synchronous, every SYNC (CiA 301).
TRANSMISSION_SYNCHRONOUS = 1
#: COB-ID bits of a PDO communication parameter (CiA 301).
PDO_NOT_VALID = 1 << 31
RTR_NOT_ALLOWED = 1 << 30
COB_ID_MASK = 0x7FF
#: First communication and mapping parameter index of each kind of PDO.
COMMUNICATION_BASE = {'rpdo': 0x1400, 'tpdo': 0x1800}
MAPPING_BASE = {'rpdo': 0x1600, 'tpdo': 0x1A00}


@dataclass(frozen=True)
class PdoLayout:
    """A wanted PDO: its kind and number, COB-ID and mapped objects (sub-index 0 each)."""

    kind: str                   # 'rpdo' or 'tpdo'
    number: int
    cob_id: int
    objects: Tuple[int, ...]

    @property
    def name(self) -> str:
        """``'TPDO1'`` for messages."""
        return f'{self.kind.upper()}{self.number}'


def wanted_layouts(node_id: int, velocity_pdo: bool) -> Dict[Tuple[str, int], PdoLayout]:
    """Return the PDOs the master uses, by (kind, number)."""
    layouts = [
        PdoLayout('rpdo', 1, COB_RPDO1 + node_id,
                  (cia402.OD_CONTROLWORD, cia402.OD_TARGET_POSITION)),
        PdoLayout('tpdo', 1, COB_TPDO1 + node_id,
                  (cia402.OD_STATUSWORD, cia402.OD_POSITION_ACTUAL_VALUE)),
    ]
    if velocity_pdo:
        layouts.append(PdoLayout('tpdo', 2, COB_TPDO2 + node_id,
                                 (cia402.OD_VELOCITY_ACTUAL_VALUE,)))
    return {(layout.kind, layout.number): layout for layout in layouts}


def mapping_entry(drive: AxisDrive, index: int) -> int:
    """Return the mapping entry value of an object: index << 16 | sub-index << 8 | bits."""
    return index << 16 | len(drive.node.object_dictionary[index])


def configure_pdos(drive: AxisDrive, velocity_pdo: bool) -> Tuple[str, ...]:
    """Map the drive's PDOs (NMT pre-operational); return the names of those left as they were.

    Raises DriveObjectError naming the object and the PDO when the drive refuses a write.
    """
    wanted = wanted_layouts(drive.node_id, velocity_pdo)
    kept = []
    for kind in ('rpdo', 'tpdo'):
        for number, pdo_map in getattr(drive.node, kind).map.items():
            layout = wanted.get((kind, number))
            try:
                if layout is None:
                    _invalidate(drive, kind, number)
                    pdo_map.clear()
                    pdo_map.enabled = False
                    continue
                if _matches(drive, layout):
                    kept.append(layout.name)
                else:
                    _write(drive, layout)
            except DriveObjectError as exc:
                raise DriveObjectError(
                    f'{exc} (mapping {kind.upper()}{number})', node_id=exc.node_id,
                    axis=exc.axis, index=exc.index, subindex=exc.subindex,
                    abort_code=exc.abort_code) from exc
            # canopen's own representation of the mapping, for decoding and packing.
            pdo_map.clear()
            for index in layout.objects:
                pdo_map.add_variable(index)
            pdo_map.cob_id = layout.cob_id
            pdo_map.trans_type = TRANSMISSION_SYNCHRONOUS
            pdo_map.rtr_allowed = kind == 'rpdo'
            pdo_map.enabled = True
            if kind == 'tpdo':
                pdo_map.subscribe()
    drive.rpdo1_packer = pdo_packer(drive.node.rpdo[1])
    return tuple(kept)


def _indices(kind: str, number: int) -> Tuple[int, int]:
    return COMMUNICATION_BASE[kind] + number - 1, MAPPING_BASE[kind] + number - 1


def _invalidate(drive: AxisDrive, kind: str, number: int) -> None:
    communication, _ = _indices(kind, number)
    try:
        cob_id = drive.sdo_read(communication, 1)
    except DriveObjectError as exc:
        if exc.abort_code == ABORT_OBJECT_DOES_NOT_EXIST:
            return                           # the drive has fewer PDOs than the EDS
        raise
    if not cob_id & PDO_NOT_VALID:
        drive.sdo_write(communication, 1, cob_id | PDO_NOT_VALID)


def _matches(drive: AxisDrive, layout: PdoLayout) -> bool:
    communication, mapping = _indices(layout.kind, layout.number)
    cob_id = drive.sdo_read(communication, 1)
    if cob_id & PDO_NOT_VALID or cob_id & COB_ID_MASK != layout.cob_id:
        return False
    if drive.sdo_read(communication, 2) != TRANSMISSION_SYNCHRONOUS:
        return False
    entries = [mapping_entry(drive, index) for index in layout.objects]
    if drive.sdo_read(mapping, 0) != len(entries):
        return False
    return all(drive.sdo_read(mapping, sub) == entry
               for sub, entry in enumerate(entries, start=1))


def _write(drive: AxisDrive, layout: PdoLayout) -> None:
    communication, mapping = _indices(layout.kind, layout.number)
    rtr = RTR_NOT_ALLOWED if layout.kind == 'tpdo' else 0
    current = drive.sdo_read(communication, 1)
    if not current & PDO_NOT_VALID:
        drive.sdo_write(communication, 1, current | PDO_NOT_VALID)   # 1: PDO invalid
    if drive.sdo_read(communication, 2) != TRANSMISSION_SYNCHRONOUS:
        drive.sdo_write(communication, 2, TRANSMISSION_SYNCHRONOUS)
    drive.sdo_write(mapping, 0, 0)                                    # 2: mapping disabled
    entries = [mapping_entry(drive, index) for index in layout.objects]
    for sub, entry in enumerate(entries, start=1):
        drive.sdo_write(mapping, sub, entry)                          # 3: the entries
    drive.sdo_write(mapping, 0, len(entries))                         # 4: mapping enabled
    drive.sdo_write(communication, 1, layout.cob_id | rtr)           # 5: PDO valid
