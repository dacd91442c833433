"""A fake drive's process data: RPDOs taken from the master, TPDOs sent at SYNC.

The PDO configuration is the one the master wrote into the drive's object dictionary, taken
at NMT start as a real drive does.  Synchronous RPDOs (transmission types 0..240) are held
until the next SYNC; TPDOs of transmission type 1..240 are sampled every that many SYNCs,
byte-aligned maps packed with one struct (:func:`~ppm_driver.cia402.pdo.pdo_packer`).
"""

from typing import Callable, Dict, List, Mapping, Optional, Tuple

import canopen

from ppm_driver import cia402
from ppm_driver.cia402.pdo import PdoPacker, pdo_packer
from ppm_driver.fake_drives.dictionary import ObjectRules
from ppm_driver.fake_drives.model import DriveModel

#: Highest synchronous PDO transmission type (CiA 301); above: event driven.
LAST_SYNCHRONOUS_TYPE = 240


class ProcessData:
    """The PDO exchange of one fake drive (called with the drive's lock held).

    :param node: the drive's canopen LocalNode.
    :param objects: its object rules, which give the live values the TPDOs carry.
    """

    def __init__(self, node: canopen.LocalNode, objects: ObjectRules) -> None:
        self._node = node
        self._objects = objects
        self._held: Dict[int, int] = {}
        self._tpdo_plan: List[Tuple[canopen.pdo.PdoMap, Optional[PdoPacker]]] = []
        self._sync_count = 0

    def take_configuration(self, on_rpdo: Callable[[canopen.pdo.PdoMap], None]) -> None:
        """Read the PDO configuration from the object dictionary (NMT start)."""
        self._node.rpdo.read()
        self._node.tpdo.read()
        self._tpdo_plan = [(pdo_map, pdo_packer(pdo_map))
                           for pdo_map in self._node.tpdo.map.values()
                           if pdo_map.enabled and pdo_map.trans_type is not None
                           and 1 <= pdo_map.trans_type <= LAST_SYNCHRONOUS_TYPE]
        for pdo_map in self._node.rpdo.map.values():
            if on_rpdo not in pdo_map.callbacks:
                pdo_map.add_callback(on_rpdo)

    def receive(self, pdo_map: canopen.pdo.PdoMap) -> Optional[Dict[int, int]]:
        """Take a received RPDO: held for the next SYNC (None), or its values to apply now."""
        values = {var.index: var.raw for var in pdo_map.map}
        if pdo_map.trans_type is not None and pdo_map.trans_type <= LAST_SYNCHRONOUS_TYPE:
            self._held.update(values)
            return None
        return values

    def on_sync(self) -> Dict[int, int]:
        """Count a SYNC; return the RPDO values held for it (object index -> raw value)."""
        self._sync_count += 1
        values, self._held = self._held, {}
        return values

    def sample_tpdos(self) -> List[Tuple[int, bytes]]:
        """Return (COB-ID, data) of the TPDOs due at this SYNC, with the live values."""
        frames = []
        for pdo_map, packer in self._tpdo_plan:
            if self._sync_count % pdo_map.trans_type:
                continue
            if packer is not None:
                layout, indices = packer
                frames.append((pdo_map.cob_id,
                               layout.pack(*(self._objects.live_value(i) or 0
                                             for i in indices))))
            else:   # bit-packed mapping: let canopen encode it
                for var in pdo_map.map:
                    var.raw = self._objects.live_value(var.index) or 0
                frames.append((pdo_map.cob_id, bytes(pdo_map.data)))
        return frames


def apply_rpdo_values(model: DriveModel, values: Mapping[int, int], now: float) -> None:
    """Apply RPDO values (object index -> raw value) to the model at ``now`` [s, monotonic].

    Mode first, then target, then controlword, so that an enable sees this cycle's target;
    an unsupported mode is ignored (a PDO has no way to refuse it).
    """
    if cia402.OD_MODES_OF_OPERATION in values:
        try:
            model.set_mode(values[cia402.OD_MODES_OF_OPERATION], now)
        except ValueError:
            pass
    if cia402.OD_TARGET_POSITION in values:
        model.target = values[cia402.OD_TARGET_POSITION]
    if cia402.OD_CONTROLWORD in values:
        model.apply_controlword(values[cia402.OD_CONTROLWORD], now)
