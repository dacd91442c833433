"""PDO mapping on its own: what configure_pdos writes to a drive, and when it writes nothing.

The drive is a stand-in for :class:`~ppm_driver.servo.drive.axis.AxisDrive`: a canopen
RemoteNode of the shipped EDS (for the object dictionary and canopen's PDO maps) whose SDO
reads and writes go to a table of the drive's values, initialised from the EDS defaults.
"""

from typing import Dict, List, Optional, Set, Tuple

import canopen
import pytest

from ppm_driver import cia402
from ppm_driver.servo import DriveObjectError
from ppm_driver.servo.drive.parameters import ABORT_OBJECT_DOES_NOT_EXIST
from ppm_driver.servo.drive.pdo_mapping import (PDO_NOT_VALID, RTR_NOT_ALLOWED,
                                                TRANSMISSION_SYNCHRONOUS, configure_pdos,
                                                mapping_entry)
from ..servo_values import fixed_servo_config

NODE_ID = 2
#: Refusal of a write the drive does not support (CiA 301: object cannot be mapped).
ABORT_CANNOT_BE_MAPPED = 0x06040041


class PdoDrive:
    """What configure_pdos reads and writes of a drive; SDO goes to :attr:`values`.

    :param missing: objects (index) the drive does not have although the EDS lists them.
    :param refuse_writes: objects (index) whose writes the drive refuses.
    """

    def __init__(self, missing: Set[int] = frozenset(),
                 refuse_writes: Set[int] = frozenset()) -> None:
        self.node_id = NODE_ID
        self.name = 'y2'
        self.node = canopen.RemoteNode(NODE_ID, str(fixed_servo_config().eds_path()))
        canopen.Network().add_node(self.node)
        self.rpdo1_packer: Optional[object] = None
        self.values: Dict[Tuple[int, int], int] = {}
        for index in range(0x1400, 0x1C00):
            if index in self.node.object_dictionary and index not in missing:
                for entry in self.node.object_dictionary[index].values():
                    self.values[(index, entry.subindex)] = entry.default or 0
        self.writes: List[Tuple[int, int, int]] = []
        self._refuse = set(refuse_writes)

    def sdo_read(self, index: int, subindex: int = 0) -> int:
        """Return a value; DriveObjectError (object does not exist) for one the drive lacks."""
        try:
            return self.values[(index, subindex)]
        except KeyError:
            raise self._error('read', index, subindex, ABORT_OBJECT_DOES_NOT_EXIST) from None

    def sdo_write(self, index: int, subindex: int, value: int) -> None:
        """Store a value and record the write; DriveObjectError for a refused object."""
        if index in self._refuse:
            raise self._error('write', index, subindex, ABORT_CANNOT_BE_MAPPED)
        if (index, subindex) not in self.values:
            raise self._error('write', index, subindex, ABORT_OBJECT_DOES_NOT_EXIST)
        self.writes.append((index, subindex, value))
        self.values[(index, subindex)] = value

    def _error(self, doing: str, index: int, subindex: int, code: int) -> DriveObjectError:
        return DriveObjectError(f'y2 (node {NODE_ID}): cannot {doing} 0x{index:04X}:{subindex}',
                                node_id=NODE_ID, axis=self.name, index=index,
                                subindex=subindex, abort_code=code)


def written(drive: PdoDrive, index: int) -> List[Tuple[int, int]]:
    """Return the (sub-index, value) writes to ``index``, in order."""
    return [(sub, value) for written_index, sub, value in drive.writes if written_index == index]


@pytest.fixture
def drive() -> PdoDrive:
    """Return a drive whose PDOs are as the EDS ships them (none mapped)."""
    return PdoDrive()


def test_the_wanted_pdos_get_their_cob_ids_and_objects(drive: PdoDrive) -> None:
    """RPDO1 0x202 (0x6040, 0x607A), TPDO1 0x182 (0x6041, 0x6064), TPDO2 0x282 (0x606C)."""
    assert configure_pdos(drive, velocity_pdo=True) == ()
    values = drive.values
    assert values[(0x1400, 1)] == 0x202
    assert values[(0x1800, 1)] == 0x182 | RTR_NOT_ALLOWED
    assert values[(0x1801, 1)] == 0x282 | RTR_NOT_ALLOWED
    for communication in (0x1400, 0x1800, 0x1801):
        assert values[(communication, 2)] == TRANSMISSION_SYNCHRONOUS
    assert [values[(0x1600, sub)] for sub in range(3)] == [
        2, mapping_entry(drive, cia402.OD_CONTROLWORD),
        mapping_entry(drive, cia402.OD_TARGET_POSITION)]
    assert [values[(0x1A00, sub)] for sub in range(3)] == [
        2, mapping_entry(drive, cia402.OD_STATUSWORD),
        mapping_entry(drive, cia402.OD_POSITION_ACTUAL_VALUE)]
    assert values[(0x1A01, 0)] == 1
    assert values[(0x1A01, 1)] == mapping_entry(drive, cia402.OD_VELOCITY_ACTUAL_VALUE)
    assert mapping_entry(drive, cia402.OD_TARGET_POSITION) == 0x607A0020


def test_canopen_maps_follow_and_rpdo1_gets_a_packer(drive: PdoDrive) -> None:
    """The canopen maps match what was written; the other PDOs are disabled."""
    configure_pdos(drive, velocity_pdo=True)
    rpdo1, tpdo1 = drive.node.rpdo[1], drive.node.tpdo[1]
    assert rpdo1.cob_id == 0x202 and rpdo1.enabled
    assert [var.index for var in rpdo1.map] == [cia402.OD_CONTROLWORD, cia402.OD_TARGET_POSITION]
    assert tpdo1.cob_id == 0x182 and tpdo1.trans_type == TRANSMISSION_SYNCHRONOUS
    assert not drive.node.rpdo[2].enabled and not drive.node.tpdo[3].enabled
    assert drive.rpdo1_packer is not None


def test_the_cia301_order_invalid_clear_entries_count_valid(drive: PdoDrive) -> None:
    """A valid TPDO1 mapped otherwise: invalid first, count 0, entries, count, valid last."""
    drive.values[(0x1800, 1)] = 0x182
    configure_pdos(drive, velocity_pdo=True)
    tpdo1 = [(index, sub, value) for index, sub, value in drive.writes
             if index in (0x1800, 0x1A00)]
    assert tpdo1[0][:2] == (0x1800, 1) and tpdo1[0][2] & PDO_NOT_VALID
    mapping = [(sub, value) for index, sub, value in tpdo1 if index == 0x1A00]
    assert mapping[0] == (0, 0) and mapping[-1] == (0, 2)
    assert [sub for sub, _ in mapping[1:-1]] == [1, 2]
    assert tpdo1[-1] == (0x1800, 1, 0x182 | RTR_NOT_ALLOWED)


def test_the_pdos_not_used_are_made_invalid(drive: PdoDrive) -> None:
    """Every other PDO of the EDS gets COB-ID bit 31 (valid ones only are written)."""
    drive.values[(0x1401, 1)] = 0x302                      # a valid RPDO2 the master does not use
    configure_pdos(drive, velocity_pdo=False)
    assert written(drive, 0x1401) == [(1, 0x302 | PDO_NOT_VALID)]
    assert drive.values[(0x1801, 1)] & PDO_NOT_VALID            # TPDO2: off without velocity
    assert written(drive, 0x1A01) == []
    assert written(drive, 0x1402) == []                         # already invalid: left alone


def test_a_mapping_already_right_is_not_written_again(drive: PdoDrive) -> None:
    """A second configure finds every wanted PDO as wanted: no write to any of them."""
    configure_pdos(drive, velocity_pdo=True)
    drive.writes.clear()
    assert configure_pdos(drive, velocity_pdo=True) == ('RPDO1', 'TPDO1', 'TPDO2')
    assert drive.writes == []


def test_only_the_pdo_that_differs_is_rewritten(drive: PdoDrive) -> None:
    """A changed TPDO1 entry: TPDO1 is rewritten, RPDO1 and TPDO2 are kept."""
    configure_pdos(drive, velocity_pdo=True)
    drive.values[(0x1A00, 2)] = mapping_entry(drive, cia402.OD_VELOCITY_ACTUAL_VALUE)
    drive.writes.clear()
    assert configure_pdos(drive, velocity_pdo=True) == ('RPDO1', 'TPDO2')
    assert {index for index, _, _ in drive.writes} == {0x1800, 0x1A00}
    assert drive.values[(0x1A00, 2)] == mapping_entry(drive, cia402.OD_POSITION_ACTUAL_VALUE)


def test_a_drive_with_fewer_pdos_than_the_eds_is_fine() -> None:
    """An unused PDO the drive does not have (object does not exist) is skipped."""
    drive = PdoDrive(missing={0x1403, 0x1603})
    configure_pdos(drive, velocity_pdo=True)
    assert drive.values[(0x1400, 1)] == 0x202


def test_a_refused_mapping_object_raises_naming_it_and_the_pdo() -> None:
    """A drive that refuses the TPDO1 mapping: DriveObjectError with the object and 'TPDO1'."""
    drive = PdoDrive(refuse_writes={0x1A00})
    with pytest.raises(DriveObjectError, match=r'\(mapping TPDO1\)') as info:
        configure_pdos(drive, velocity_pdo=True)
    error = info.value
    assert error.index == 0x1A00 and error.node_id == NODE_ID
    assert error.abort_code == ABORT_CANNOT_BE_MAPPED


def test_a_missing_wanted_pdo_raises_drive_object_error() -> None:
    """A drive without TPDO1's communication object: DriveObjectError naming 0x1800."""
    drive = PdoDrive(missing={0x1800})
    with pytest.raises(DriveObjectError, match=r'0x1800.*\(mapping TPDO1\)') as info:
        configure_pdos(drive, velocity_pdo=True)
    assert info.value.abort_code == ABORT_OBJECT_DOES_NOT_EXIST
