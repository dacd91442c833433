"""The SYNC cycle as the master sees it: one Protocol, two backends, and the choice between them.

Every ``cycle_time`` the cycle sends SYNC on the deadline, then RPDO1 of each drive.  The
drives answer the SYNC with their TPDOs and apply the RPDO at the next SYNC (CiA 402 cyclic
synchronous position).  A late cycle never sends two SYNCs closer than half a period (drives
locked to SYNC report a lost synchronisation): the cycle is skipped and counted.

The cycle reads the frames from a :class:`~ppm_driver.servo.cycle.table.CycleTable` that the
master writes (:class:`~ppm_driver.servo.drive.axis.AxisDrive` on every change) and records
there the targets each SYNC applies; nothing on its path takes a lock of the master.  It runs

* in a process of its own (:class:`~ppm_driver.servo.cycle.in_process.CycleProcess`, the
  default where the bus can be opened by two processes: ``socketcan``, ``ppm_ipc``): no
  thread of the master's interpreter (ROS executors, planner, logging) can delay it; or
* as a thread of the master (:class:`~ppm_driver.servo.cycle.in_thread.CycleThread`): for a
  bus object given to the DriveSystem, python-can's in-process ``virtual`` bus, interfaces
  one process holds exclusively, or ``cycle_process: false``.

Both offer :class:`CycleBackend`, which is all the drive system and its supervision use.
"""

from typing import Protocol

from ppm_driver.servo.config import ServoConfig
from ppm_driver.servo.cycle.table import CycleTable

#: Interfaces that two processes can open at once (the cycle process needs its own).
SHAREABLE_INTERFACES = ('socketcan', 'ppm_ipc')


def uses_cycle_process(config: ServoConfig, bus_given: bool) -> bool:
    """Return whether the SYNC cycle of ``config`` runs in a process of its own.

    :param bus_given: whether the drive system was handed an open bus object (which only
        this process can use).
    """
    return bool(config.cycle_process) and not bus_given \
        and config.interface in SHAREABLE_INTERFACES


class CycleBackend(Protocol):
    """What a SYNC cycle offers the drive system, in a thread or in a process of its own."""

    #: Whether our own SYNC frames reach the master's receive thread (a separate sender).
    echoes_sync: bool
    #: The table shared with the cycle: the master's frames and targets, the SYNCs sent.
    table: CycleTable

    def launch(self) -> None:
        """Prepare the cycle when the bus opens (a child process opens its own bus)."""

    def start(self) -> None:
        """Send SYNC and the RPDOs every period from now on; BusError if it cannot."""

    def stop(self) -> None:
        """Send nothing more (no SYNC, no setpoints) until started again."""

    def close(self) -> None:
        """Stop and release what :meth:`launch` prepared."""

    def supervise(self) -> None:
        """Check the cycle's health (called from the supervisor thread, never blocks long)."""

    @property
    def running(self) -> bool:
        """Whether the cycle sends SYNC."""

    @property
    def period(self) -> float:
        """SYNC period [s]."""

    @property
    def overruns(self) -> int:
        """Cycles skipped: more than a period late, or too close to the last SYNC."""

    @property
    def realtime(self) -> bool:
        """Whether the thread that sends SYNC runs at SCHED_FIFO."""
