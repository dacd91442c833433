"""Several fake drives on one bus, with the thread that keeps them alive.

:class:`FakeDriveSet` hosts the drives in-process (unit tests, the ROS ``bringup --sim``) or
in their own process (:mod:`ppm_driver.fake_drives.cli`, e.g. on vcan0).  Its housekeeping
thread boots drives, sends heartbeats, takes delayed state changes and watches the master's
heartbeat; its answer thread sends the SDO answers a profile delays.
"""

import logging
import threading
import time
from typing import Dict, Iterable, Iterator, List, Mapping, Optional, Tuple, Union

import can
import canopen

from ppm_driver.canbus import BusOpenError, open_bus
from ppm_driver.config_paths import find_config
from ppm_driver.fake_drives.drive import FakeDrive
from ppm_driver.fake_drives.drive_file import file_object_dictionary, file_profile
from ppm_driver.fake_drives.errors import FakeBusError, FakeDriveConfigError
from ppm_driver.fake_drives.faults import FaultKind
from ppm_driver.fake_drives.guarding import RemoteRequestListener
from ppm_driver.fake_drives.model import DEFAULT_STROKE_COUNTS
from ppm_driver.fake_drives.network import FakeNetwork
from ppm_driver.fake_drives.profiles import DriveProfile, get_profile

LOGGER = logging.getLogger(__name__)

#: Object dictionary of the fake drives (shipped in config/).
DEFAULT_EDS = 'ppm_fake_drive.eds'
#: Tick of the housekeeping thread: boot delays, heartbeats, consumer checks [s].
HOUSEKEEPING_PERIOD_S = 0.005


class FakeDriveSet:
    """Several fake drives on one bus, with a housekeeping thread.

    :param bus_or_channel: an open python-can bus, or a channel name opened with
        ``interface`` (e.g. ``'vcan0'`` with ``'socketcan'``, any name with ``'virtual'``).
    :param node_ids: node IDs of the drives.
    :param interface: python-can interface used when a channel name is given.
    :param eds: object dictionary file (default: the shipped ``ppm_fake_drive.eds``).
    :param boot_delays: per node ID, time from power-on / reset to boot-up [s].
    :param initial_positions: per node ID, physical position at power-on [counts].
    :param stroke: mechanical stroke of every fake slider [counts].
    :param profile: how strictly the drives behave: a name of
        :data:`~ppm_driver.fake_drives.profiles.PROFILES` or a profile; default ``strict``.
    :param drive_file: a vendor's EDS/DCF file: the drives then have its objects, access,
        limits, PDOs, modes and velocity unit, and the profile's behaviour otherwise (see
        :mod:`~ppm_driver.fake_drives.drive_file`); ``eds`` must then be None.
    """

    def __init__(self, bus_or_channel: Union[can.BusABC, str], node_ids: Iterable[int],
                 interface: str = 'virtual', eds: Optional[str] = None,
                 boot_delays: Optional[Mapping[int, float]] = None,
                 initial_positions: Optional[Mapping[int, int]] = None,
                 stroke: Tuple[int, int] = DEFAULT_STROKE_COUNTS,
                 profile: Union[str, DriveProfile, None] = None,
                 drive_file: Optional[str] = None) -> None:
        ids = list(node_ids)
        if not ids or len(set(ids)) != len(ids):
            raise FakeDriveConfigError(f'node IDs must be unique and not empty, got {ids}')
        if eds is not None and drive_file is not None:
            raise FakeDriveConfigError('give the fake drives an eds or a drive_file, not both')
        self.profile = get_profile(profile)
        eds_path = eds or str(find_config(DEFAULT_EDS) or DEFAULT_EDS)
        dictionaries: Dict[int, Union[str, canopen.ObjectDictionary]] = {
            node_id: eds_path if drive_file is None else file_object_dictionary(
                drive_file, node_id) for node_id in ids}
        if drive_file is not None:
            self.profile = file_profile(self.profile, dictionaries[ids[0]])
        boot_delays = boot_delays or {}
        initial_positions = initial_positions or {}
        self.drives: Dict[int, FakeDrive] = {
            node_id: FakeDrive(node_id, dictionaries[node_id], self.profile,
                               initial_positions.get(node_id, 0), stroke,
                               boot_delay=boot_delays.get(node_id, 0.0))
            for node_id in ids}
        if isinstance(bus_or_channel, can.BusABC):
            bus, self._own_bus = bus_or_channel, False
        else:
            bus, self._own_bus = _open_bus(interface, bus_or_channel), True
        self.network = FakeNetwork(bus, self.drives)
        self.network.NOTIFIER_CYCLE = HOUSEKEEPING_PERIOD_S * 20
        for drive in self.drives.values():
            drive.attach(self.network)
        self.network.subscribe(0x080, self._on_sync)
        for can_id in range(0x701, 0x780):
            if can_id - 0x700 not in self.drives:
                self.network.subscribe(can_id, self._on_heartbeat)
        self.network.connect()
        self.network.notifier.add_listener(RemoteRequestListener(self.drives))
        self._stop = threading.Event()
        self._schedule: List[Tuple[float, int, FaultKind, dict]] = []
        self._schedule_lock = threading.Lock()
        self._started = time.monotonic()
        self._threads = [
            threading.Thread(target=self._housekeeping, name='ppm-fake-drives', daemon=True),
            threading.Thread(target=self.network.run_later, args=(self._stop,),
                             name='ppm-fake-drives-sdo', daemon=True)]
        for thread in self._threads:
            thread.start()

    def __getitem__(self, node_id: int) -> FakeDrive:
        return self.drives[node_id]

    def __iter__(self) -> Iterator[FakeDrive]:
        return iter(self.drives.values())

    def __enter__(self) -> 'FakeDriveSet':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def inject_fault(self, node_id: int, kind: FaultKind, **kwargs: object) -> None:
        """Inject a fault into one drive now (see :meth:`FakeDrive.inject_fault`)."""
        self.drives[node_id].inject_fault(kind, **kwargs)

    def schedule_fault(self, at: float, node_id: int, kind: FaultKind,
                       **kwargs: object) -> None:
        """Inject a fault ``at`` seconds after this set started."""
        if node_id not in self.drives:
            raise FakeDriveConfigError(f'no fake drive with node ID {node_id}')
        with self._schedule_lock:
            self._schedule.append((self._started + at, node_id, FaultKind(kind), kwargs))

    def wait_booted(self, timeout: float) -> bool:
        """Wait until every drive has sent its boot-up message; return whether they did."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(drive.booted for drive in self.drives.values()):
                return True
            time.sleep(HOUSEKEEPING_PERIOD_S)
        return False

    def close(self) -> None:
        """Stop the drives and release the bus (if the set opened it)."""
        self._stop.set()
        for thread in self._threads:
            thread.join(2.0)
        if self.network.notifier is not None:
            self.network.notifier.stop(1.0)
        if self._own_bus:
            self.network.bus.shutdown()

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        for drive in self.drives.values():
            drive.on_sync(timestamp)

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        for drive in self.drives.values():
            drive.on_master_heartbeat(can_id, data, timestamp)

    def _housekeeping(self) -> None:
        while not self._stop.wait(HOUSEKEEPING_PERIOD_S):
            try:
                self._tick()
            except Exception:   # noqa: B902 - the fakes must outlive a bad tick
                LOGGER.exception('fake drive housekeeping failed')

    def _tick(self) -> None:
        now = time.monotonic()
        self.network.send_due(now)
        for drive in self.drives.values():
            drive.housekeeping(now)
        with self._schedule_lock:
            due = [entry for entry in self._schedule if entry[0] <= now]
            self._schedule = [entry for entry in self._schedule if entry[0] > now]
        for _, node_id, kind, kwargs in due:
            self.drives[node_id].inject_fault(kind, **kwargs)


def _open_bus(interface: str, channel: str) -> can.BusABC:
    """Open the fake drives' bus (no bitrate: theirs is the master's); FakeBusError if not."""
    try:
        return open_bus(interface, channel)
    except BusOpenError as exc:
        raise FakeBusError(f'cannot open CAN bus {interface}/{channel} for the fake drives: '
                           f'{exc.reason}{exc.hint}') from exc
