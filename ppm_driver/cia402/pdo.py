"""Packing a mapped PDO into one :class:`struct.Struct`, for the frames sent every cycle.

Setting each mapped variable through canopen costs several times more per frame than one
``struct.pack``; the mapping itself (which objects, in which order) stays canopen's.  The
map is read duck-typed, so this module needs no canopen import.
"""

import struct
from typing import Any, Optional, Tuple

#: A struct packing a PDO's variables and the object indices they come from, in order.
PdoPacker = Tuple[struct.Struct, Tuple[int, ...]]


def pdo_packer(pdo_map: Any) -> Optional[PdoPacker]:
    """Return a struct for the map's byte-aligned variables and their indices, or None.

    :param pdo_map: a canopen ``PdoMap`` (its ``map`` lists variables with ``index``,
        ``length`` [bits] and ``od``, whose ``STRUCT_TYPES`` and ``data_type`` give the
        layout).
    :returns: None when a variable is bit-packed (its length is not its type's full size):
        such a map is encoded by canopen.
    """
    formats, indices = [], []
    for var in pdo_map.map:
        layout = var.od.STRUCT_TYPES.get(var.od.data_type)
        if not isinstance(layout, struct.Struct) or var.length != layout.size * 8:
            return None
        formats.append(layout.format.lstrip('<'))
        indices.append(var.index)
    return struct.Struct('<' + ''.join(formats)), tuple(indices)
