"""Another CANopen master on the bus: heard before we start, or while we run.

Another master gives itself away by a SYNC (COB-ID 0x080) or a heartbeat from our master node
ID.  python-can never hands us our own frames; the SYNCs of our cycle process do reach us
(another sender), so with it a SYNC is another master's unless :class:`OwnSyncs
<ppm_driver.servo.cycle.own_syncs.OwnSyncs>` matches it to one of ours by its time; without it
any SYNC is.  Before :meth:`DriveSystem.configure` starts our SYNC and heartbeat it refuses to
start; while we run it is a latched fault.
"""

import time

import can

from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.cycle.backend import CycleBackend
from ppm_driver.servo.cycle.own_syncs import OwnSyncs
from ppm_driver.servo.drive.axis import COB_SYNC
from ppm_driver.servo.errors import SecondMasterError
from ppm_driver.servo.status import FaultCause
from ppm_driver.servo.supervision.callbacks import guarded


class ForeignMasterWatch:
    """Tells our SYNCs from another master's and refuses or latches another master.

    :param core: the shared state.
    :param cycle: the SYNC cycle: how many SYNCs it sent, whether ours come back to us.
    """

    def __init__(self, core: SystemCore, cycle: CycleBackend) -> None:
        self.core = core
        self._cycle = cycle
        # Our SYNCs come back to us only from a cycle process; then they are told apart.
        self._own_syncs = OwnSyncs(cycle.table) if cycle.echoes_sync else None
        self._foreign_reported = False

    @guarded('SYNC handler')
    def on_sync(self, msg: can.Message) -> None:
        """Count a SYNC of our cycle process, or report another master's."""
        cycle = self._cycle
        own = self._own_syncs
        if own is None or not own.is_ours(msg.timestamp):
            self.on_foreign_master(COB_SYNC, own.verdict if own is not None else '')
            return
        core = self.core
        with core.lock:
            core.cycle_count = cycle.table.syncs_sent
            core.changed.notify_all()

    @guarded('second master check')
    def on_foreign_master(self, cob_id: int, detail: str = '') -> None:
        """Note another master: a SYNC, or a heartbeat of our node ID, that we did not send.

        ``detail``: how the frame was told from ours (for the log).
        """
        core = self.core
        if self._foreign_reported or (core.foreign_master is not None
                                      and not core.master_active):
            return                       # lock-free: a foreign SYNC may come 1000 times/s
        what = 'SYNC' if cob_id == COB_SYNC else 'master heartbeat'
        error = SecondMasterError(
            f'another CANopen master is on the bus: a {what} frame (COB-ID 0x{cob_id:03X}) '
            f'that this driver did not send' + (f' ({detail})' if detail else ''), cob_id)
        with core.lock:
            if core.foreign_master is None:
                core.foreign_master = error
            active = core.master_active
        if active:
            self._foreign_reported = True
            core.report_fault(error, ('second-master',), FaultCause.SECOND_MASTER)

    def refuse_second_master(self, listen_until: float) -> None:
        """Before our SYNC and heartbeat start: listen until then; SecondMasterError if heard.

        :param listen_until: time.monotonic() until which to listen (from the bus opening).
        """
        core = self.core
        if core.master_active:
            return                   # we run: another master would already be a fault
        remaining = listen_until - time.monotonic()
        if remaining > 0:
            core.closing.wait(remaining)
        with core.lock:
            foreign = core.foreign_master
            if foreign is None:
                core.master_active = True     # our heartbeat starts with the next supervision
        if foreign is not None:
            raise foreign

    def forget_foreign_master(self) -> None:
        """Start looking afresh (before a new configure)."""
        with self.core.lock:
            self.core.foreign_master = None
            self._foreign_reported = False
        if self._own_syncs is not None:
            self._own_syncs.restart()
