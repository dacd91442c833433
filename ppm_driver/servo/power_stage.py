"""The power stage of the drives: enable, disable, quick stop, homing and fault reset.

:class:`PowerStage` carries out what :class:`~ppm_driver.servo.system.DriveSystem` offers for
the power stage: it checks that the command is allowed now (bus open, drives configured, no
latched fault, the right mode, homed where ``homing_required``), has the
:class:`~ppm_driver.servo.drive.state_walk.StateWalker` walk the CiA 402 transitions, and
latches a failed enable or homing as a fault (every axis then stops).  A quick stop raises the
core's stop generation, so that an enable or homing in progress ends at once.
"""

import time
from typing import Iterable, List, Optional

from ppm_driver import cia402
from ppm_driver.cia402.profile import FAULT_STATES, Command, OperationMode, State
from ppm_driver.servo.config import ServoConfig
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.drive.axis import AxisDrive, Phase
from ppm_driver.servo.drive.state_walk import StateWalker, with_error_code
from ppm_driver.servo.errors import (BusError, DriveError, DriveFaultError,
                                     QuickStopInterruptError)
from ppm_driver.servo.status import FaultCause

#: Cycles to hold controlword 0 before a fault reset, so that bit 7 rises.
FAULT_RESET_EDGE_CYCLES = 2


class PowerStage:
    """Enable, disable, quick stop, homing and fault reset of the drives of one core.

    :param core: the shared state of the drive system.
    :param walker: walks the drives through the CiA 402 transitions.
    """

    def __init__(self, core: SystemCore, walker: StateWalker) -> None:
        self._core = core
        self._walker = walker
        self.config: ServoConfig = core.config

    def enable(self, timeout: Optional[float] = None) -> None:
        """Walk every drive to OPERATION ENABLED following the target (see DriveSystem)."""
        core = self._core
        timeout = self.config.timeouts.enable if timeout is None else timeout
        deadline = time.monotonic() + timeout
        self.require_ready('enable')
        self.raise_if_faulted('enable')
        with core.lock:
            since = core.stop_generation
            if self.config.homing_required:
                unhomed = [d.label() for d in core.drives if not d.homed]
                if unhomed:
                    raise DriveError(f'cannot enable: {", ".join(unhomed)} not homed '
                                     f'(homing_required is set: home the axes first)')
            for drive in core.drives:
                if drive.mode is not OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
                    raise DriveError(f'cannot enable: {drive.label()} is in mode '
                                     f'{drive.mode.name}', node_id=drive.node_id,
                                     axis=drive.name)
        try:
            self._walker.enable(core.drives, deadline, since)
        except QuickStopInterruptError:
            raise
        except DriveError as exc:
            self._latch(exc, ('enable', exc.node_id), FaultCause.ENABLE_FAILED)
            raise
        with core.lock:
            self._walker.check_not_stopped(core.drives, since, 'enable')
            for drive in core.drives:
                drive.hold_position()
                drive.expect_enabled = True

    def disable(self, timeout: Optional[float] = None) -> None:
        """Walk the enabled drives to SWITCHED ON (transition 5)."""
        core = self._core
        timeout = self.config.timeouts.state if timeout is None else timeout
        core.require_open()
        with core.lock:
            for drive in core.drives:
                drive.expect_enabled = False
            enabled = [d for d in core.drives
                       if d.phase is Phase.READY and d.state is State.OPERATION_ENABLED]
        self._walker.walk(enabled, State.SWITCHED_ON, timeout)

    def quick_stop(self) -> None:
        """Command a quick stop on every drive; ends a running enable or homing (no wait)."""
        with self._core.lock:
            self._core.stop_generation += 1
            for drive in self._core.drives:
                drive.expect_enabled = False
                drive.controlword = Command.QUICK_STOP.controlword
            self._core.changed.notify_all()

    def home(self, timeout: Optional[float] = None,
             axes: Optional[Iterable[str]] = None) -> None:
        """Home ``axes`` (names; None: all) in mode 6, then SWITCHED ON in mode 8."""
        core, walker, timeouts = self._core, self._walker, self.config.timeouts
        timeout = timeouts.homing if timeout is None else timeout
        self.require_ready('home')
        self.raise_if_faulted('home')
        drives = self._select(axes)
        with core.lock:
            since = core.stop_generation
            if any(d.expect_enabled for d in core.drives):
                raise DriveError('cannot home while enabled: disable the drives first')
            for drive in drives:
                reason = drive.skipped_objects.get((cia402.OD_HOMING_METHOD, 0))
                if reason is not None:
                    raise DriveError(f'cannot home {drive.label()}: its homing method 0x6098 '
                                     f'could not be set ({reason})', node_id=drive.node_id,
                                     axis=drive.name)
        walker.walk(drives, State.SWITCHED_ON, timeouts.state, since=since)
        try:
            walker.run_homing(drives, timeout, since)
        except QuickStopInterruptError:
            for drive in drives:   # back to mode 8 for the next enable; no fault to latch
                walker.set_mode(drive, OperationMode.CYCLIC_SYNCHRONOUS_POSITION, timeouts.state)
            raise
        except DriveError as exc:
            self._latch(exc, ('homing', exc.node_id), FaultCause.HOMING_FAILED)
            raise
        walker.leave_homing(drives)

    def reset_fault(self, timeout: Optional[float] = None) -> None:
        """Clear the latched faults by a fault reset walk to SWITCHED ON."""
        core = self._core
        timeout = self.config.timeouts.state if timeout is None else timeout
        core.require_open()
        with core.lock:
            if not core.latch and not any(d.state in FAULT_STATES for d in core.drives):
                return                                    # nothing to reset
            if not core.bus_ok:
                raise BusError(f'cannot reset: bus not usable ({core.bus_error})')
            for drive in core.drives:
                if drive.phase is not Phase.READY:
                    raise DriveFaultError(f'cannot reset: {drive.label()} is not configured '
                                          f'({drive.phase.value})', node_id=drive.node_id,
                                          axis=drive.name)
                if not drive.heartbeat_ok:
                    raise DriveFaultError(f'cannot reset: {drive.label()} is silent (no '
                                          f'heartbeat)', node_id=drive.node_id, axis=drive.name)
            for drive in core.drives:
                drive.expect_enabled = False
                drive.controlword = Command.DISABLE_VOLTAGE.controlword
            faults_before = len(core.latch)
        core.wait_for_cycle(timeout, cycles=FAULT_RESET_EDGE_CYCLES)
        try:
            self._walker.walk(core.drives, State.SWITCHED_ON, timeout, allow_fault_reset=True)
        except DriveError as exc:
            drive = next((d for d in core.drives if d.node_id == exc.node_id), None)
            raise with_error_code(drive, exc) from exc
        with core.lock:
            if len(core.latch) > faults_before:
                raise core.latch.errors[faults_before]
            core.latch.clear()
            for drive in core.drives:
                drive.fault = None
                drive.warning = None
                drive.pdo_ok = True
                drive.hold_position()

    # ------------------------------------------------------------------------------------
    # Refusals

    def require_ready(self, action: str) -> None:
        """Raise DriveError naming ``action`` unless the bus is open and every drive configured."""
        core = self._core
        core.require_open()
        with core.lock:
            for drive in core.drives:
                if drive.phase is not Phase.READY:
                    raise DriveError(f'cannot {action}: {drive.label()} is not configured '
                                     f'({drive.phase.value}); configure the drives first',
                                     node_id=drive.node_id, axis=drive.name)

    def raise_if_faulted(self, action: str) -> None:
        """Raise the refusal of ``action`` while a fault is latched."""
        with self._core.lock:
            if self._core.latch:
                raise self._core.latch.refusal(action)

    # ------------------------------------------------------------------------------------
    # Internals

    def _latch(self, exc: DriveError, key: tuple, cause: FaultCause) -> None:
        drive = next((d for d in self._core.drives if d.node_id == exc.node_id), None)
        self._core.report_fault(exc, key, cause, drive)

    def _select(self, axes: Optional[Iterable[str]]) -> List[AxisDrive]:
        drives = self._core.drives
        if axes is None:
            return list(drives)
        names = list(axes)
        selected = [d for d in drives if d.name in names]
        unknown = set(names) - {d.name for d in selected}
        if unknown or not selected:
            raise DriveError(f'unknown axes {sorted(unknown)}; axes are '
                             f'{", ".join(self.config.axis_names)}')
        return selected
