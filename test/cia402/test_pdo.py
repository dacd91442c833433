"""The PDO packer: one struct for a byte-aligned map, None for a bit-packed one."""

import struct
from types import SimpleNamespace
from typing import Sequence, Tuple

import canopen.objectdictionary as od

from ppm_driver import cia402
from ppm_driver.cia402.pdo import pdo_packer


def _pdo_map(variables: Sequence[Tuple[int, int, int]]) -> SimpleNamespace:
    """Return a duck-typed PDO map of (index, data type, length [bits]) variables."""
    return SimpleNamespace(map=[
        SimpleNamespace(index=index, length=length,
                        od=SimpleNamespace(STRUCT_TYPES=od.ODVariable.STRUCT_TYPES,
                                           data_type=data_type))
        for index, data_type, length in variables])


def test_byte_aligned_map_packs_in_order() -> None:
    """Controlword (u16) + target position (i32): 6 bytes, indices in mapping order."""
    packer = pdo_packer(_pdo_map([(cia402.OD_CONTROLWORD, od.UNSIGNED16, 16),
                                  (cia402.OD_TARGET_POSITION, od.INTEGER32, 32)]))
    assert packer is not None
    layout, indices = packer
    assert layout.size == 6
    assert indices == (cia402.OD_CONTROLWORD, cia402.OD_TARGET_POSITION)
    assert layout.pack(0x000F, -2) == struct.pack('<Hi', 0x000F, -2)


def test_bit_packed_map_is_left_to_canopen() -> None:
    """A variable mapped shorter than its type cannot be packed with a struct."""
    assert pdo_packer(_pdo_map([(cia402.OD_STATUSWORD, od.UNSIGNED16, 8)])) is None


def test_type_without_struct_is_left_to_canopen() -> None:
    """A boolean has no struct layout of its own size."""
    assert pdo_packer(_pdo_map([(0x2000, od.BOOLEAN, 1)])) is None


def test_empty_map_packs_nothing() -> None:
    """No variables: an empty struct."""
    layout, indices = pdo_packer(_pdo_map([]))
    assert layout.size == 0 and indices == ()
