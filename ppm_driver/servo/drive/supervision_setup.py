"""Bring-up of a drive's NMT state and of how master and drive watch each other.

:class:`SupervisionSetup` is the first step of a drive's bring-up and owns the objects of the
life signs: NMT enter pre-operational, sent again when the drive's next state report still
shows another state (a self-starting drive that goes operational by itself just after the
command); then, chosen per drive from its object dictionary:

* **consumer heartbeat** where the drive has 0x1016 (in the EDS and answering an SDO read) and
  the file's limits let it hold the master's node ID: producer heartbeat 0x1017 =
  ``heartbeat_period``, consumer heartbeat 0x1016:01 = master node ID and
  ``drive_consumer_timeout``;
* **node guarding** (:mod:`~ppm_driver.servo.supervision.guarding`) where it has guard time
  0x100C and life time factor 0x100D instead, or where 0x1016 cannot hold the master's value
  (the file's HighLimit, or the drive refuses the write for range): 0x1017 = 0, 0x100C, 0x100D,
  and the master's guarding requests from then on;
* neither: refused, naming the objects and what to do.
"""

import logging
import time
from typing import Callable

from ppm_driver.servo.core import NMT_ENTER_PRE_OPERATIONAL, SystemCore
from ppm_driver.servo.drive.axis import NMT_PRE_OPERATIONAL, AxisDrive
from ppm_driver.servo.drive.parameters import (ABORT_OBJECT_DOES_NOT_EXIST,
                                               ABORT_SUBINDEX_DOES_NOT_EXIST,
                                               CONSUMER_HEARTBEAT, PRODUCER_HEARTBEAT,
                                               DriveObject, Need, ParameterWrite)
from ppm_driver.servo.errors import DriveObjectError, DriveTimeoutError, ServoConfigError
from ppm_driver.servo.supervision.guarding import (OD_GUARD_TIME, OD_LIFE_TIME_FACTOR,
                                                   NodeGuard, guarding_values)

#: Times NMT enter pre-operational is sent again when a state report after it shows another
#: NMT state (each wait for a report lasts the state timeout, at least 3 heartbeat periods).
NMT_COMMAND_RETRIES = 3
#: SDO aborts of a value the drive refuses for its range (CiA 301).
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_TOO_HIGH = 0x06090031
ABORT_VALUE_TOO_LOW = 0x06090032
RANGE_ABORTS = (ABORT_VALUE_RANGE, ABORT_VALUE_TOO_HIGH, ABORT_VALUE_TOO_LOW)

GUARD_TIME = DriveObject(OD_GUARD_TIME, 0, 'guard time', 'UNSIGNED16', Need.REQUIRED)
LIFE_TIME_FACTOR = DriveObject(OD_LIFE_TIME_FACTOR, 0, 'life time factor', 'UNSIGNED8',
                               Need.REQUIRED)

Write = Callable[[AxisDrive, ParameterWrite], None]


class SupervisionSetup:
    """NMT pre-operational and the life signs of each drive at its bring-up.

    :param core: the shared state (``core.guards`` holds the guarded drives).
    :param write: writes one parameter as the bring-up does (read, write if different).
    """

    def __init__(self, core: SystemCore, write: Write) -> None:
        self.core = core
        self._write = write

    def enter_pre_operational(self, drive: AxisDrive) -> None:
        """NMT enter pre-operational, the drive's life signs, a state report in pre-operational.

        DriveTimeoutError when no report shows pre-operational (the command is sent again up
        to :data:`NMT_COMMAND_RETRIES` times when a report shows another state).
        """
        core, config = self.core, self.core.config
        with core.lock:
            seen = drive.heartbeats
        core.send_nmt(drive, NMT_ENTER_PRE_OPERATIONAL)
        if self._use_node_guarding(drive):
            self._start_guarding(drive)
        else:
            with core.lock:
                core.guards.pop(drive.node_id, None)
            self._write(drive, ParameterWrite(PRODUCER_HEARTBEAT,
                                              round(config.heartbeat_period * 1000),
                                              'heartbeat_period'))
        self._wait_pre_operational(drive, seen)

    def handles(self, write: ParameterWrite) -> bool:
        """Return whether ``write`` (of ``parameter_writes``) is a life-sign object of here."""
        return write.obj in (PRODUCER_HEARTBEAT, CONSUMER_HEARTBEAT)

    def write_parameter(self, drive: AxisDrive, write: ParameterWrite) -> None:
        """Write 0x1017 / 0x1016 for a heartbeat drive; nothing for a guarded one.

        A consumer heartbeat the drive refuses for range turns to node guarding where the drive
        has it, else DriveObjectError saying what to do.
        """
        with self.core.lock:
            guarded = drive.node_id in self.core.guards
        if guarded:
            return
        if write.obj is not CONSUMER_HEARTBEAT:
            self._write(drive, write)
            return
        try:
            self._write(drive, write)
        except DriveObjectError as exc:
            if exc.abort_code not in RANGE_ABORTS:
                raise
            why = f'the drive refused it for range (abort 0x{exc.abort_code:08X})'
            if not self._has_node_guarding(drive):
                raise self._consumer_refused(drive, write.value, why) from exc
            self.core.notice(logging.WARNING, f'{drive.label()}: consumer heartbeat 0x1016:01 '
                             f'= 0x{write.value:08X}: {why}; node guarding 0x100C/0x100D '
                             f'instead')
            self._start_guarding(drive)

    # ------------------------------------------------------------------------------------
    # The choice

    def _use_node_guarding(self, drive: AxisDrive) -> bool:
        """Return whether the drive is guarded (True) or consumes the master's heartbeat."""
        value = self._consumer_value()
        guarding = self._has_node_guarding(drive)
        if drive.in_eds(CONSUMER_HEARTBEAT.index, CONSUMER_HEARTBEAT.subindex):
            limit = drive.node.object_dictionary[CONSUMER_HEARTBEAT.index][
                CONSUMER_HEARTBEAT.subindex].max
            if limit is not None and value > limit:
                why = (f'its EDS {drive.eds} limits 0x1016:01 to {limit} (0x{limit:X}), '
                       f'below 0x{value:08X}')
                if not guarding:
                    raise self._consumer_refused(drive, value, why)
                self.core.notice(logging.INFO, f'{drive.label()}: {why}: node guarding '
                                 f'0x100C/0x100D instead of the consumer heartbeat')
                return True
            try:
                drive.sdo_read(CONSUMER_HEARTBEAT.index, CONSUMER_HEARTBEAT.subindex)
                return False
            except DriveObjectError as exc:
                if exc.abort_code not in (ABORT_OBJECT_DOES_NOT_EXIST,
                                          ABORT_SUBINDEX_DOES_NOT_EXIST) or not guarding:
                    raise
        if not guarding:
            raise DriveObjectError(
                f'{drive.label()}: the drive has neither a consumer heartbeat 0x1016 nor node '
                f'guarding 0x100C/0x100D (EDS {drive.eds}): it could not stop by itself when '
                f'the master is lost, so it is refused; if the drive has one of them, the EDS '
                f'must list it', node_id=drive.node_id, axis=drive.name,
                index=CONSUMER_HEARTBEAT.index, subindex=CONSUMER_HEARTBEAT.subindex)
        self.core.notice(logging.INFO, f'{drive.label()}: no consumer heartbeat 0x1016: node '
                         f'guarding 0x100C/0x100D watches master and drive')
        return True

    @staticmethod
    def _has_node_guarding(drive: AxisDrive) -> bool:
        return drive.in_eds(OD_GUARD_TIME) and drive.in_eds(OD_LIFE_TIME_FACTOR)

    def _consumer_value(self) -> int:
        config = self.core.config
        return (config.master_node_id << 16) | round(config.drive_consumer_timeout * 1000)

    def _consumer_refused(self, drive: AxisDrive, value: int, why: str) -> DriveObjectError:
        config = self.core.config
        return DriveObjectError(
            f'{drive.label()}: consumer heartbeat 0x1016:01 = 0x{value:08X} (master_node_id '
            f'{config.master_node_id} in bits 16..23, drive_consumer_timeout '
            f'{config.drive_consumer_timeout:g} s in bits 0..15): {why}.  The drive has no '
            f'node guarding 0x100C/0x100D (EDS {drive.eds}) either, so it could not stop by '
            f'itself when the master is lost.  If the drive takes a node ID in 0x1016 '
            f'(its manual), correct HighLimit of [1016sub1] in the EDS to 0xFFFFFFFF; '
            f'otherwise the drive cannot be used', node_id=drive.node_id, axis=drive.name,
            index=CONSUMER_HEARTBEAT.index, subindex=CONSUMER_HEARTBEAT.subindex)

    # ------------------------------------------------------------------------------------
    # Node guarding and the pre-operational wait

    def _start_guarding(self, drive: AxisDrive) -> None:
        """0x1017 = 0 (guarding answers share its COB-ID), 0x100C, 0x100D; requests on."""
        config = self.core.config
        try:
            guard_ms, factor = guarding_values(config.heartbeat_period,
                                               config.drive_consumer_timeout)
        except ServoConfigError as exc:
            raise DriveObjectError(f'{drive.label()}: {exc}', node_id=drive.node_id,
                                   axis=drive.name, index=OD_GUARD_TIME) from exc
        self._write(drive, ParameterWrite(PRODUCER_HEARTBEAT, 0, 'node guarding (no heartbeat)'))
        self._write(drive, ParameterWrite(GUARD_TIME, guard_ms, 'heartbeat_period'))
        self._write(drive, ParameterWrite(LIFE_TIME_FACTOR, factor, 'drive_consumer_timeout'))
        with self.core.lock:
            self.core.guards[drive.node_id] = NodeGuard(drive.node_id, guard_ms / 1000.0,
                                                        active=True)
        self.core.notice(logging.DEBUG, f'{drive.label()}: node guarding, guard time '
                         f'{guard_ms} ms, life time factor {factor}')

    def _wait_pre_operational(self, drive: AxisDrive, seen: int) -> None:
        core, config = self.core, self.core.config
        wait = max(config.timeouts.state, 3 * config.heartbeat_period)
        what = 'node guarding answer' if drive.node_id in core.guards else 'heartbeat'
        sent = 1
        deadline = time.monotonic() + wait
        with core.lock:
            while True:
                if drive.heartbeats > seen:
                    if drive.nmt_state == NMT_PRE_OPERATIONAL:
                        return
                    if sent <= NMT_COMMAND_RETRIES:
                        shown, seen = drive.nmt_state, drive.heartbeats
                        core.notice(logging.WARNING, f'{drive.label()}: {what} shows NMT '
                                    f'{shown} after NMT enter pre-operational (a self-starting '
                                    f'drive may have started just after the command): sending '
                                    f'it again ({sent} of {NMT_COMMAND_RETRIES})')
                        sent += 1
                        core.send_nmt(drive, NMT_ENTER_PRE_OPERATIONAL)
                        deadline = time.monotonic() + wait
                        continue
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise DriveTimeoutError(
                        f'{drive.label()}: no {what} in NMT PRE-OPERATIONAL within {wait:g} s '
                        f'after NMT enter pre-operational, sent {sent} times (last state '
                        f'{drive.nmt_state})', node_id=drive.node_id, axis=drive.name)
                core.changed.wait(remaining)
