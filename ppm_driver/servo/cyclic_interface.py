"""The cyclic interface of the drives: setpoints out, TPDO feedback in, by SYNC number.

:class:`CyclicInterface` checks setpoints (software limits, the largest step the axis can move
in the time since the previous one) and writes them into the cycle table, as the immediate
target or queued for the SYNC at which the drives apply them; and it reads the feedback the
TPDOs brought, the newest or that answering a given SYNC.  What motion's axis interface needs
of :class:`~ppm_driver.servo.system.DriveSystem` goes through here.
"""

import time
from typing import Optional, Sequence, Tuple

from ppm_driver.cia402.profile import OperationMode, State
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.cycle.table import QUEUE_CYCLES, CycleTable
from ppm_driver.servo.drive.axis import AxisDrive
from ppm_driver.servo.errors import DriveError
from ppm_driver.servo.setpoints import check_setpoints, check_step


class CyclicInterface:
    """Setpoints and feedback of the drives of one core, through the cycle's table.

    :param core: the shared state of the drive system.
    :param table: the table the SYNC cycle sends from.
    """

    def __init__(self, core: SystemCore, table: CycleTable) -> None:
        self._core = core
        self._config = core.config
        self._table = table

    @property
    def first_open_sync(self) -> int:
        """Return the number of the first SYNC whose RPDOs are not taken yet."""
        return self._table.syncs_sent + 2

    def send_setpoints(self, positions: Sequence[float], sync: Optional[int] = None) -> None:
        """Check the target positions [m] and hand them to the cycle (see DriveSystem)."""
        core = self._core
        values = check_setpoints(self._config.axes, positions)
        now = time.monotonic()
        with core.lock:
            if core.latch:
                raise core.latch.refusal('send setpoints')
            for drive in core.drives:
                if not (drive.expect_enabled and drive.state is State.OPERATION_ENABLED
                        and drive.mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION):
                    raise DriveError(f'{drive.label()} is not enabled in cyclic synchronous '
                                     f'position mode (state {drive.state.value}); enable the '
                                     f'drives first', node_id=drive.node_id, axis=drive.name)
            queue = sync is not None
            if queue:
                first = self.first_open_sync
                if sync - first >= QUEUE_CYCLES - 1:
                    raise DriveError(f'setpoints for SYNC {sync} are more than {QUEUE_CYCLES} '
                                     f'cycles ahead of the bus (next SYNC {first - 1})')
                sync = max(sync, first)          # late: with the next SYNC that can take it
            period = self._config.cycle_time
            for drive, value in zip(core.drives, values):
                previous = drive.last_setpoint_time
                if queue and drive.last_setpoint_sync is not None and previous is not None:
                    check_step(drive.axis, period, drive.last_setpoint, 0.0, value,
                               (sync - drive.last_setpoint_sync) * period)
                else:
                    check_step(drive.axis, period, drive.last_setpoint, previous, value, now)
            for drive, value in zip(core.drives, values):
                counts = drive.scaling.position_to_counts(value)
                if not (queue and drive.queue_target(sync, counts)):
                    drive.target_counts = counts
                drive.last_setpoint = value
                drive.last_setpoint_time = now
                drive.last_setpoint_sync = sync if queue else None

    def actual_positions(self, sync: Optional[int] = None) -> Tuple[float, float, float]:
        """Return the positions [m] of the newest TPDO1s, or of those answering ``sync``."""
        with self._core.lock:
            first, second, third = (
                feedback(d, d.position() if sync is None else d.position_at(sync),
                         'position') for d in self._core.drives)
        return first, second, third

    def answered_syncs(self) -> Tuple[Optional[int], ...]:
        """Return per drive the SYNC its newest TPDO1 answered (None: none matched yet)."""
        with self._core.lock:
            return tuple(d.positions_by_sync[-1][0] if d.positions_by_sync else None
                         for d in self._core.drives)

    def actual_velocities(self) -> Tuple[float, float, float]:
        """Return the newest velocities [m/s] (TPDO2, or differences of TPDO1 positions)."""
        with self._core.lock:
            first, second, third = (feedback(d, d.velocity(), 'velocity')
                                    for d in self._core.drives)
        return first, second, third


def feedback(drive: AxisDrive, value: Optional[float], what: str) -> float:
    """Return ``value`` (a ``what`` of ``drive``); DriveError when none was received yet."""
    if value is None:
        raise DriveError(f'no {what} received from {drive.label()} yet',
                         node_id=drive.node_id, axis=drive.name)
    return value
