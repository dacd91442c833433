"""Walking drives through the CiA 402 state machine, and the waits on their statusword.

Every wait is an explicit call with a timeout; a drive that does not get there raises a
:class:`~ppm_driver.servo.errors.DriveTimeoutError` whose message names the cause the
statusword shows: local control (bit 9 "remote" = 0), no power-stage voltage (bit 4), a
refused transition 4 (safe torque off, enable input), a mode display 0x6061 that does not show
the mode, or a drive that does not follow the target (bit 12 in mode 8).
"""

import dataclasses
import logging
import time
from typing import Optional, Sequence

from ppm_driver import cia402
from ppm_driver.cia402.profile import Command, ControlBit, OperationMode, State, StatusBit
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.drive.axis import EXCHANGING, AxisDrive
from ppm_driver.cia402.emcy import describe_emcy, format_emcy
from ppm_driver.servo.errors import (DriveError, DriveFaultError, DriveTimeoutError,
                                     QuickStopInterruptError, ServoError)
from ppm_driver.cia402.profile import FAULT_STATES

#: Poll interval of the waits, bounding how late a wait notices its deadline [s].
WAIT_SLICE_S = 0.05
#: Cycles the drive needs to see a new homing start before its statusword counts.
HOMING_ACK_CYCLES = 2
#: Shortest pause between two SDO reads of the mode display 0x6061 [s].
MODE_POLL_MIN_S = 0.002


class StateWalker:
    """Commands CiA 402 transitions one at a time through the controlword of RPDO1."""

    def __init__(self, core: SystemCore) -> None:
        self.core = core

    def walk(self, drives: Sequence[AxisDrive], goal: State, timeout: float,
             allow_fault_reset: bool = False, since: Optional[int] = None) -> None:
        """Drive each of ``drives`` to ``goal`` through the CiA 402 transition table.

        :param since: the quick-stop generation when the operation began; a quick stop since
            then ends the walk at once (QuickStopInterruptError), before any further command.
        """
        core = self.core
        deadline = time.monotonic() + timeout
        with core.lock:
            while True:
                if since is not None:
                    self.check_not_stopped(drives, since, f'going to {goal.value}')
                pending = [d for d in drives if d.state is not goal]
                if not pending:
                    return
                for drive in pending:
                    self._command_next(drive, goal, allow_fault_reset, deadline - timeout / 2)
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    drive = pending[0]
                    raise DriveTimeoutError(
                        f'{drive.label()} did not reach {goal.value} within {timeout:g} s '
                        f'(stuck in {drive.state.value}{stuck_hint(drive, goal)})',
                        node_id=drive.node_id, axis=drive.name)
                core.changed.wait(min(remaining, WAIT_SLICE_S))

    def _command_next(self, drive: AxisDrive, goal: State, allow_fault_reset: bool,
                      patience_end: float) -> None:
        state = drive.state
        if drive.phase not in EXCHANGING:
            raise DriveError(f'{drive.label()} is no longer configured ({drive.phase.value})',
                             node_id=drive.node_id, axis=drive.name)
        if state in FAULT_STATES and not allow_fault_reset:
            emcy = drive.last_emcy
            detail = f'; last {format_emcy(emcy.code, emcy.register)}' if emcy else ''
            raise DriveFaultError(f'{drive.label()} is in {state.value}{detail}; reset the '
                                  f'fault first', node_id=drive.node_id, axis=drive.name,
                                  emcy_code=emcy.code if emcy else None)
        if drive.statusword is not None and not drive.statusword & StatusBit.REMOTE:
            raise DriveError(f'{drive.label()} is under local control (statusword bit 9 '
                             f'"remote" = 0): it ignores the controlword; give the control '
                             f'back to the bus at the drive', node_id=drive.node_id,
                             axis=drive.name)
        if state is State.QUICK_STOP_ACTIVE and time.monotonic() < patience_end:
            return   # transition 12 follows by itself once the ramp is done
        try:
            transition = cia402.next_transition(state, goal)
        except KeyError:
            return   # not ready to switch on, fault reaction active, unknown: the drive moves
        if transition is not None:
            drive.controlword = transition.command.controlword

    def check_not_stopped(self, drives: Sequence[AxisDrive], since: int, what: str) -> None:
        """Raise QuickStopInterruptError if quick_stop() was called since generation ``since``.

        Call with the core's lock held.
        """
        if self.core.stop_generation != since:
            drive = drives[0] if drives else None
            raise QuickStopInterruptError(
                f'{what} interrupted by a quick stop: the drives stop and lose torque',
                node_id=drive.node_id if drive else None, axis=drive.name if drive else None)

    def enable(self, drives: Sequence[AxisDrive], deadline: float,
               since: Optional[int] = None) -> None:
        """Confirm mode 8, hold the actual positions, go to OPERATION ENABLED, wait for bit 12.

        :param deadline: time.monotonic() by which every drive must follow the target.
        :param since: quick-stop generation at the start (see :meth:`walk`).
        """
        for drive in drives:
            self.confirm_mode(drive, OperationMode.CYCLIC_SYNCHRONOUS_POSITION,
                              self.core.config.timeouts.state)
        with self.core.lock:
            for drive in drives:
                drive.hold_position()
        self.walk(drives, State.OPERATION_ENABLED, max(0.0, deadline - time.monotonic()),
                  since=since)
        self.wait_following(drives, max(0.0, deadline - time.monotonic()))

    def run_homing(self, drives: Sequence[AxisDrive], timeout: float, since: int) -> None:
        """From SWITCHED ON: mode 6, OPERATION ENABLED, homing start, wait for attained.

        :param since: quick-stop generation at the start (see :meth:`walk`).
        """
        core, timeouts = self.core, self.core.config.timeouts
        for drive in drives:
            self.set_mode(drive, OperationMode.HOMING, timeouts.state)
        self.walk(drives, State.OPERATION_ENABLED, timeouts.enable, since=since)
        with core.lock:
            self.check_not_stopped(drives, since, 'homing')
            start_cycle = core.cycle_count
            for drive in drives:
                drive.forget_home()
                drive.expect_enabled = True
                drive.controlword = Command.ENABLE_OPERATION.controlword \
                    | ControlBit.HOMING_START
        self.wait_homing(drives, start_cycle, HOMING_ACK_CYCLES, timeout, since)

    def leave_homing(self, drives: Sequence[AxisDrive]) -> None:
        """After homing: back to SWITCHED ON and mode 8, homed, holding the new position.

        The home offset is the master's where the drive has no 0x607C
        (:meth:`apply_home_offset`).
        """
        core, timeouts = self.core, self.core.config.timeouts
        with core.lock:
            for drive in drives:
                drive.expect_enabled = False
                drive.controlword = Command.ENABLE_OPERATION.controlword
        self.walk(drives, State.SWITCHED_ON, timeouts.state)
        for drive in drives:
            self.set_mode(drive, OperationMode.CYCLIC_SYNCHRONOUS_POSITION, timeouts.state)
            self.apply_home_offset(drive)
        with core.lock:
            for drive in drives:
                drive.homed = True
                drive.hold_position()

    def apply_home_offset(self, drive: AxisDrive) -> None:
        """Make the home read ``homing_offset`` where the drive could not take 0x607C.

        CiA 402 homing makes the home position the drive's position ``home offset``, 0 without
        the object: the master then keeps the offset in the axis's scaling (drive counts at
        0 m) and writes the software limits 0x607D again in the drive's counts, so that
        neither positions nor limits shift.  DriveError (not homed) if the limits cannot be
        written.
        """
        if (cia402.OD_HOME_OFFSET, 0) not in drive.skipped_objects:
            return
        axis = drive.axis
        if not axis.homing_offset:
            return
        scaling = dataclasses.replace(
            axis.scaling, zero_counts=-axis.scaling.position_to_counts(axis.homing_offset))
        low = scaling.position_to_counts(axis.lower_limit)
        high = scaling.position_to_counts(axis.upper_limit)
        for subindex, value in ((1, min(low, high)), (2, max(low, high))):
            if (cia402.OD_SOFTWARE_POSITION_LIMIT, subindex) in drive.skipped_objects:
                continue
            try:
                drive.sdo_write(cia402.OD_SOFTWARE_POSITION_LIMIT, subindex, value)
            except ServoError as exc:
                raise DriveError(f'{drive.label()}: homed, but the home offset the master '
                                 f'applies (the drive has no 0x607C) needs the software limits '
                                 f'0x607D in the drive\'s counts, and writing them failed: '
                                 f'{exc}', node_id=drive.node_id, axis=drive.name) from exc
        with self.core.lock:
            drive.scaling = scaling
        self.core.notice(logging.INFO, f'{drive.label()}: homed; home offset '
                         f'{axis.homing_offset:g} m applied by the master (no 0x607C), software '
                         f'limits 0x607D = {min(low, high)}..{max(low, high)} counts')

    def wait_following(self, drives: Sequence[AxisDrive], timeout: float) -> None:
        """Wait until each drive in mode 8 sets statusword bit 12 (it follows the target)."""
        core = self.core

        def following(drive: AxisDrive) -> bool:
            return bool((drive.statusword or 0) & StatusBit.CSP_DRIVE_FOLLOWS_TARGET)

        with core.lock:
            if core.changed.wait_for(
                    lambda: all(following(d) for d in drives) or bool(core.latch), timeout):
                if core.latch:
                    raise core.latch.errors[0]
                return
            late = next(d for d in drives if not following(d))
            raise DriveTimeoutError(
                f'{late.label()} is OPERATION ENABLED but does not follow the target '
                f'(statusword bit 12 = 0 in cyclic synchronous position mode) within '
                f'{timeout:g} s: its interpolation or SYNC settings may not match',
                node_id=late.node_id, axis=late.name)

    def wait_homing(self, drives: Sequence[AxisDrive], start_cycle: int,
                    ack_cycles: int, timeout: float, since: int) -> None:
        """Wait for homing attained and target reached (bits 12, 10) on every drive."""
        core = self.core
        done_bits = StatusBit.HOMING_ATTAINED | StatusBit.TARGET_REACHED
        deadline = time.monotonic() + timeout
        with core.lock:
            while True:
                if core.latch:
                    raise core.latch.errors[0]
                self.check_not_stopped(drives, since, 'homing')
                acknowledged = core.cycle_count >= start_cycle + ack_cycles
                if acknowledged and all((d.statusword or 0) & done_bits == done_bits
                                        for d in drives):
                    return
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    late = [d for d in drives if (d.statusword or 0) & done_bits != done_bits]
                    drive = late[0] if late else drives[0]
                    raise DriveTimeoutError(f'{drive.label()}: homing not attained within '
                                            f'{timeout:g} s', node_id=drive.node_id,
                                            axis=drive.name)
                core.changed.wait(min(remaining, WAIT_SLICE_S))

    def set_mode(self, drive: AxisDrive, mode: OperationMode, timeout: float) -> None:
        """Write 0x6060 and wait until the display 0x6061 shows it; then it is the mode."""
        drive.sdo_write(cia402.OD_MODES_OF_OPERATION, 0, int(mode))
        self.confirm_mode(drive, mode, timeout)

    def confirm_mode(self, drive: AxisDrive, mode: OperationMode, timeout: float) -> None:
        """Poll the mode display 0x6061 until it shows ``mode``; DriveTimeoutError if not."""
        deadline = time.monotonic() + timeout
        pause = max(MODE_POLL_MIN_S, self.core.config.cycle_time)
        shown: Optional[int] = None
        while True:
            shown = drive.sdo_read(cia402.OD_MODES_OF_OPERATION_DISPLAY)
            if shown == int(mode):
                break
            if time.monotonic() > deadline:
                raise DriveTimeoutError(
                    f'{drive.label()}: modes of operation display 0x6061 shows {shown}, not '
                    f'{int(mode)} ({mode.name}), {timeout:g} s after 0x6060 = {int(mode)} was '
                    f'written: the drive has not taken the mode', node_id=drive.node_id,
                    axis=drive.name)
            time.sleep(pause)
        with self.core.lock:
            drive.mode = mode


def with_error_code(drive: Optional[AxisDrive], exc: DriveError) -> DriveError:
    """Add the error code 0x603F of a drive that stays in FAULT to the error of a reset."""
    if drive is None or drive.state not in FAULT_STATES:
        return exc
    try:
        code = drive.sdo_read(cia402.OD_ERROR_CODE)
    except ServoError:
        return exc
    return DriveFaultError(f'{exc}; error code 0x603F = 0x{code:04X} ({describe_emcy(code)})',
                           node_id=drive.node_id, axis=drive.name, emcy_code=code)


def stuck_hint(drive: AxisDrive, goal: State) -> str:
    """Say what the statusword shows about why ``drive`` does not reach ``goal``."""
    statusword = drive.statusword
    if statusword is None:
        return '; no statusword received'
    if not statusword & StatusBit.REMOTE:
        return '; under local control (statusword bit 9 "remote" = 0)'
    if drive.state is State.NOT_READY_TO_SWITCH_ON:
        return '; the drive is still initialising'
    if goal is State.OPERATION_ENABLED and drive.state is State.SWITCHED_ON:
        if not statusword & StatusBit.VOLTAGE_ENABLED:
            return ('; transition 4 refused and no power-stage voltage (statusword bit 4 = '
                    '0): main power off or safe torque off?')
        return '; transition 4 refused: safe torque off active or enable input low?'
    return ''
