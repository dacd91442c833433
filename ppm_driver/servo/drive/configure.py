"""Bring-up of one drive after its boot-up message, and of drives that boot late.

For each drive, in its own thread (each drive has its own SDO channel):

1. NMT enter pre-operational (a self-starting drive may have gone operational by itself, and
   drives refuse PDO configuration in operational), the drive's life signs (heartbeats or
   node guarding) and a state report that shows pre-operational (:mod:`.supervision_setup`);
2. device type 0x1000 must be CiA 402; where the drive has them, its supported modes 0x6502
   must list CSP (mode 8), and its velocity unit 0x60A9 must match the axis's
   ``velocity_unit`` (the refusal says what to write); a factor group that makes the
   configured units mean something else is reported (:mod:`.drive_units`);
3. the parameters of :func:`~ppm_driver.servo.drive.parameters.parameter_writes`, fitted to
   the EDS (:mod:`.eds_check`, which refused what cannot be before anything was written):
   each read first and written only if it differs; an optional object the EDS or the drive
   lacks, that is read-only, or whose range does not hold the value is skipped (or clamped
   into the range) with a warning; the master's own checks keep the configured values;
4. the mode display 0x6061 must show 8 (cyclic synchronous position);
5. the PDO mapping (:mod:`.pdo_mapping`), NMT start, the first TPDO, CiA 402 transitions to
   SWITCHED ON.

Any failure, whatever its kind, leaves the drive "absent" (picked up again at its next
boot-up) and surfaces as a :class:`~ppm_driver.servo.errors.ServoError` naming the drive,
the object and the EDS file; no thread ends on an exception.
"""

import logging
import threading
import time
from typing import Callable, List, Optional, Sequence

from ppm_driver import cia402
from ppm_driver.cia402.profile import Command, OperationMode, State
from ppm_driver.device_file import DeviceCapabilities
from ppm_driver.servo.core import NMT_RESET_NODE, NMT_START, SystemCore
from ppm_driver.servo.drive.axis import NMT_OPERATIONAL, AxisDrive, Phase
from ppm_driver.servo.errors import (DriveError, DriveObjectError, DriveTimeoutError,
                                     ServoError)
from ppm_driver.servo.drive.parameters import (ABORT_WRITE_ONLY, FOLLOWING_ERROR_TIMEOUT,
                                               FOLLOWING_ERROR_WINDOW, LIMIT_HIGH, LIMIT_LOW,
                                               Need, parameter_writes, ParameterWrite,
                                               SI_UNIT_VELOCITY, SKIPPABLE_ABORTS)
from ppm_driver.servo.drive.drive_units import factor_notes, read_factor_group, read_if_present
from ppm_driver.servo.drive.eds_check import Fit, FittedWrite, csp_refusal, fitted_writes
from ppm_driver.servo.drive.pdo_mapping import configure_pdos
from ppm_driver.servo.scaling import velocity_unit_refusal
from ppm_driver.servo.drive.state_walk import StateWalker
from ppm_driver.servo.drive.supervision_setup import SupervisionSetup
from ppm_driver.cia402.profile import FAULT_STATES

#: Pause between NMT commands to different drives (some drives drop NMT bursts) [s].
NMT_COMMAND_GAP_S = 0.002
#: Objects whose configured values the master also checks itself, by (index, sub-index).
OWN_CHECKS = {
    (FOLLOWING_ERROR_WINDOW.index, 0): 'following-error check',
    (FOLLOWING_ERROR_TIMEOUT.index, 0): 'following-error check',
    (LIMIT_LOW.index, LIMIT_LOW.subindex): 'software-limit check',
    (LIMIT_HIGH.index, LIMIT_HIGH.subindex): 'software-limit check',
}


class BringUp:
    """Configures drives: at :meth:`DriveSystem.configure` and whenever one boots later."""

    def __init__(self, core: SystemCore, walker: StateWalker) -> None:
        self.core = core
        self.walker = walker
        self.supervision = SupervisionSetup(core, self._write)
        self._worker: Optional[threading.Thread] = None

    # ------------------------------------------------------------------------------------
    # Threads

    def start_worker(self) -> None:
        """Start the thread that configures drives whose boot-up comes late."""
        self._worker = threading.Thread(target=self._work, name='ppm-servo-worker',
                                        daemon=True)
        self._worker.start()

    def stop_worker(self, timeout: float) -> None:
        """Stop that thread (the core's ``closing`` event is set)."""
        self.core.jobs.put(None)
        if self._worker is not None:
            self._worker.join(timeout)
        self._worker = None

    def reset_and_configure(self, start_sync: Callable[[], None]) -> None:
        """NMT reset node, boot-up messages, SYNC, each drive configured (SWITCHED ON).

        A drive that has not booted within ``timeouts.boot`` raises DriveTimeoutError after
        the others are configured; it is configured as soon as it boots.  Otherwise the
        ServoError of the first drive that failed is raised.
        """
        core, timeout = self.core, self.core.config.timeouts.boot
        with core.lock:
            core.pickup_enabled = False
            for drive in core.drives:
                drive.phase = Phase.BOOTING
                drive.booted = False
                drive.forget_home()
                drive.expect_enabled = False
        for drive in core.drives:
            core.send_nmt(drive, NMT_RESET_NODE)
            time.sleep(NMT_COMMAND_GAP_S)
        with core.lock:
            core.changed.wait_for(lambda: all(d.booted for d in core.drives), timeout)
            booted = [d for d in core.drives if d.booted]
            missing = [d for d in core.drives if not d.booted]
            for drive in missing:
                drive.phase = Phase.ABSENT
            core.pickup_enabled = True     # from now on a boot-up message brings a drive up
        start_sync()
        errors = self.configure_all(booted)
        if missing:
            names = ', '.join(d.label() for d in missing)
            raise DriveTimeoutError(
                f'no boot-up message from {names} within {timeout:g} s; it is configured as '
                f'soon as it boots', node_id=missing[0].node_id, axis=missing[0].name)
        if errors:
            raise errors[0]

    def wait_configured(self, timeout: float) -> None:
        """Wait until every drive is configured (e.g. after a late boot); DriveTimeoutError."""
        core = self.core
        with core.lock:
            if not core.changed.wait_for(
                    lambda: all(d.phase is Phase.READY for d in core.drives), timeout):
                missing = [d for d in core.drives if d.phase is not Phase.READY]
                raise DriveTimeoutError(
                    f'{", ".join(d.label() for d in missing)} not configured within '
                    f'{timeout:g} s', node_id=missing[0].node_id, axis=missing[0].name)

    def configure_all(self, drives: Sequence[AxisDrive]) -> List[ServoError]:
        """Configure drives concurrently; return the errors (one per failed drive)."""
        errors: List[ServoError] = []

        def configure(drive: AxisDrive) -> None:
            try:
                self.configure_drive(drive)
            except ServoError as exc:
                errors.append(exc)

        threads = [threading.Thread(target=configure, args=(d,), name=f'ppm-config-{d.name}')
                   for d in drives]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        return errors

    def _work(self) -> None:
        core = self.core
        while True:
            drive = core.jobs.get()
            if drive is None or core.closing.is_set():
                return
            try:
                self.configure_drive(drive)
            except ServoError as exc:
                core.notice(logging.ERROR, f'late bring-up of {drive.label()} failed: {exc}')

    # ------------------------------------------------------------------------------------
    # One drive

    def configure_drive(self, drive: AxisDrive) -> None:
        """Configure one drive to SWITCHED ON; ServoError (any failure) naming what failed."""
        try:
            self._steps(drive)
        except Exception as exc:   # noqa: B902 - every failure must surface as a ServoError
            error = exc if isinstance(exc, ServoError) else DriveError(
                f'{drive.label()}: configuration failed: {exc!r} (EDS {drive.eds})',
                node_id=drive.node_id, axis=drive.name)
            with self.core.lock:
                drive.phase = Phase.ABSENT      # picked up again by its next boot-up
                drive.fault = str(error)
                self.core.changed.notify_all()
            if error is exc:
                raise
            raise error from exc

    def _steps(self, drive: AxisDrive) -> None:
        core, config = self.core, self.core.config
        core.require_open()
        with core.lock:
            drive.phase = Phase.CONFIGURING
            drive.mode = OperationMode.CYCLIC_SYNCHRONOUS_POSITION
            drive.controlword = Command.DISABLE_VOLTAGE.controlword
            drive.position_counts = None
            drive.statusword = None
            drive.state = State.UNKNOWN
            drive.fault = None
            drive.warning = None
            drive.skipped_objects.clear()
        index = config.axes.index(drive.axis)
        fitted = {(f.write.obj.index, f.write.obj.subindex): f for f in fitted_writes(
            config, index, DeviceCapabilities(drive.node.object_dictionary, drive.eds))}
        self.supervision.enter_pre_operational(drive)
        drive.check_device_type()
        self._check_drive_modes(drive)
        self._check_velocity_unit(drive)
        self._report_factors(drive)
        for write in parameter_writes(drive.axis, config, f'axes[{index}].'):
            fit = fitted.get((write.obj.index, write.obj.subindex))
            if self.supervision.handles(write):
                self.supervision.write_parameter(drive, write)
            elif fit is not None:
                self._apply(drive, fit)
            else:
                self._write(drive, write)
        self.walker.confirm_mode(drive, OperationMode.CYCLIC_SYNCHRONOUS_POSITION,
                                 config.timeouts.state)
        kept = configure_pdos(drive, config.velocity_pdo)
        if kept:
            core.notice(logging.DEBUG, f'{drive.label()}: {", ".join(kept)} already mapped')
        self._start(drive)

    def _check_drive_modes(self, drive: AxisDrive) -> None:
        """Refuse a drive whose supported drive modes 0x6502 do not list CSP (mode 8)."""
        modes = read_if_present(drive, cia402.OD_SUPPORTED_DRIVE_MODES)
        refusal = csp_refusal(modes, drive.label())
        if refusal:
            raise DriveObjectError(refusal, node_id=drive.node_id, axis=drive.name,
                                   index=cia402.OD_SUPPORTED_DRIVE_MODES)

    def _check_velocity_unit(self, drive: AxisDrive) -> None:
        """Compare the axis's velocity unit with what the drive reports in 0x60A9."""
        unit = drive.axis.velocity_unit
        code = read_if_present(drive, SI_UNIT_VELOCITY.index)
        if code is None:
            self.core.notice(logging.INFO, f'{drive.label()}: the drive does not report its '
                             f'velocity unit (no 0x60A9); velocity_unit {unit} is as the '
                             f'configuration says, unchecked')
            return
        index = self.core.config.axes.index(drive.axis)
        refusal = velocity_unit_refusal(code, unit, f'{drive.label()}: axes[{index}]')
        if refusal:
            raise DriveObjectError(refusal, node_id=drive.node_id, axis=drive.name,
                                   index=SI_UNIT_VELOCITY.index)

    def _report_factors(self, drive: AxisDrive) -> None:
        """Warn when the drive's factor group makes the configured units mean other units."""
        for note in factor_notes(read_factor_group(drive)):
            self.core.notice(logging.WARNING, f'{drive.label()}: {note}')

    def _apply(self, drive: AxisDrive, fitted: FittedWrite) -> None:
        """Do one write as the EDS allows it: write, clamp, read only, or skip."""
        write = fitted.write
        if fitted.fit is Fit.SKIP:
            self._skip(drive, write, fitted.reason)
        elif fitted.fit is Fit.CLAMP:
            self.core.notice(logging.WARNING, f'{drive.label()}: {fitted.reason}')
            self._write(drive, write)
        elif fitted.fit is Fit.READ_ONLY:
            self._check_read_only(drive, write, fitted.reason)
        else:
            self._write(drive, write)

    def _check_read_only(self, drive: AxisDrive, write: ParameterWrite, access: str) -> None:
        """Read an object the EDS makes read-only: it must hold the value, unless optional."""
        obj = write.obj
        current = read_if_present(drive, obj.index, obj.subindex)
        if current == write.value:
            return
        if obj.need is Need.OPTIONAL:
            self._skip(drive, write, f'{access}, the drive holds {current}')
            return
        raise DriveObjectError(
            f'{drive.label()}: {obj.label()} is {access} and holds {current}, but '
            f'{write.key} needs {write.value}', node_id=drive.node_id, axis=drive.name,
            index=obj.index, subindex=obj.subindex)

    def _write(self, drive: AxisDrive, write: ParameterWrite) -> None:
        """Read the object; write it when it differs; skip an optional one the drive lacks."""
        obj = write.obj
        if not drive.in_eds(obj.index, obj.subindex):
            if obj.need is Need.OPTIONAL:
                self._skip(drive, write, f'not in the EDS {drive.eds}')
                return
            raise DriveObjectError(
                f'{drive.label()}: {obj.label()} is {obj.need.value} but not in the EDS '
                f'{drive.eds}', node_id=drive.node_id, axis=drive.name, index=obj.index,
                subindex=obj.subindex)
        current: Optional[int] = None
        try:
            current = drive.sdo_read(obj.index, obj.subindex)
        except DriveObjectError as exc:
            if exc.abort_code in SKIPPABLE_ABORTS and obj.need is Need.OPTIONAL:
                self._skip(drive, write, f'the drive does not have it, abort '
                           f'0x{exc.abort_code:08X}')
                return
            if exc.abort_code != ABORT_WRITE_ONLY:
                raise self._named(exc, write) from exc
        if current == write.value:
            return                              # already set: not written again
        try:
            drive.sdo_write(obj.index, obj.subindex, write.value)
        except DriveObjectError as exc:
            if exc.abort_code in SKIPPABLE_ABORTS and obj.need is Need.OPTIONAL:
                self._skip(drive, write, f'read-only at {current}' if current is not None
                           else f'abort 0x{exc.abort_code:08X}')
                return
            raise self._named(exc, write) from exc

    def _skip(self, drive: AxisDrive, write: ParameterWrite, reason: str) -> None:
        obj = write.obj
        with self.core.lock:
            drive.skipped_objects[(obj.index, obj.subindex)] = reason
        own = OWN_CHECKS.get((obj.index, obj.subindex))
        kept = f'; the master\'s own {own} keeps the configured value' if own else ''
        self.core.notice(logging.WARNING, f'{drive.label()}: optional {obj.label()} skipped '
                         f'({reason}): {write.key} ({write.value} in the drive\'s units) is '
                         f'not applied, the drive\'s own value is unchecked{kept}')

    @staticmethod
    def _named(exc: DriveObjectError, write: ParameterWrite) -> DriveObjectError:
        return DriveObjectError(f'{exc} (configuration key {write.key})', node_id=exc.node_id,
                                axis=exc.axis, index=exc.index, subindex=exc.subindex,
                                abort_code=exc.abort_code)

    def _start(self, drive: AxisDrive) -> None:
        """NMT start, first TPDO, transitions to SWITCHED ON."""
        core, config = self.core, self.core.config
        core.send_nmt(drive, NMT_START)
        deadline = max(config.timeouts.state, 3 * config.heartbeat_period)
        with core.lock:
            if not core.changed.wait_for(lambda: drive.nmt_state == NMT_OPERATIONAL,
                                         deadline):
                raise DriveTimeoutError(
                    f'{drive.label()}: no heartbeat in NMT OPERATIONAL within {deadline:g} s '
                    f'after NMT start (last state {drive.nmt_state})',
                    node_id=drive.node_id, axis=drive.name)
            drive.last_heartbeat = time.monotonic()
            drive.heartbeat_ok = True
            drive.pdo_ok = True
            drive.last_tpdo = None
            drive.phase = Phase.STARTING
            if not core.changed.wait_for(lambda: drive.position_counts is not None,
                                         config.timeouts.state):
                raise DriveTimeoutError(
                    f'{drive.label()}: no TPDO within {config.timeouts.state:g} s after NMT '
                    f'start (is SYNC running?)', node_id=drive.node_id, axis=drive.name)
            drive.hold_position()
            faulted = drive.state in FAULT_STATES
            if faulted:
                # Configured, but faulted: the first TPDO latched the fault; a fault reset
                # brings it to SWITCHED ON like the others.
                drive.phase = Phase.READY
                core.changed.notify_all()
        if faulted:
            core.notice(logging.WARNING, f'{drive.label()} configured but in '
                        f'{drive.state.value}')
            return
        self.walker.walk([drive], State.SWITCHED_ON, config.timeouts.state)
        with core.lock:
            drive.phase = Phase.READY
            core.changed.notify_all()
        core.notice(logging.INFO, f'{drive.label()} configured, SWITCHED ON')
