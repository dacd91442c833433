"""StateWalker on its own: each CiA 402 transition of a walk, faults, refusals, timeouts.

The drives are small stand-ins for :class:`~ppm_driver.servo.drive.axis.AxisDrive` that take
the transition a controlword commands (``cia402.transition_for``, as the fake drives do) the
next time the walker looks at them, as a drive answers in its next TPDO: every walk is
deterministic and no bus is involved.
"""

import contextlib
import threading
import time
from typing import Iterator, List, Optional, Set

import pytest

from ppm_driver import cia402
from ppm_driver.cia402.profile import (STATE_STATUSWORD, Command, ControlBit, OperationMode,
                                       State, StatusBit)
from ppm_driver.servo import (DriveError, DriveFaultError, DriveTimeoutError,
                              QuickStopInterruptError)
from ppm_driver.servo.core import SystemCore
from ppm_driver.servo.drive.axis import EmcyRecord, Phase
from ppm_driver.servo.drive.state_walk import StateWalker, stuck_hint, with_error_code
from ..servo_values import fixed_servo_config

#: A walk that must succeed is given this long [s] (the stand-ins answer at once).
WALK_TIMEOUT_S = 1.0
#: A walk that must time out is given this long [s].
SHORT_TIMEOUT_S = 0.1
#: Long enough for a drive taking one transition per wait slice to walk 2 -> 3 -> 4 [s].
STUCK_TIMEOUT_S = 0.5


class StandInDrive:
    """What StateWalker reads and writes of a drive; a command is taken when next looked at.

    :param refuse: commands the drive ignores (e.g. ENABLE_OPERATION under safe torque off).
    :param fault_on: a command on which the drive goes to FAULT instead.
    :param homes: whether homing, once started in mode 6, is attained.
    """

    def __init__(self, node_id: int, state: State = State.SWITCH_ON_DISABLED,
                 refuse: Set[Command] = frozenset(), fault_on: Optional[Command] = None,
                 voltage: bool = True, remote: bool = True, homes: bool = True) -> None:
        self.node_id = node_id
        self.name = f'y{node_id}'
        self.phase = Phase.READY
        self.mode = OperationMode.CYCLIC_SYNCHRONOUS_POSITION
        self.mode_display = int(self.mode)
        self.last_emcy: Optional[EmcyRecord] = None
        self.homed = False
        self.skipped_objects: dict = {}     # optional objects not written (none here)
        self.expect_enabled = False
        self.held = 0
        self.transitions: List[int] = []
        self.sdo_writes: List[tuple] = []
        self.error_code = 0x7300
        self._refuse = set(refuse)
        self._homes = homes
        self._fault_on = fault_on
        self._extra_bits = (StatusBit.VOLTAGE_ENABLED if voltage else 0) \
            | (StatusBit.REMOTE if remote else 0)
        self._controlword = Command.DISABLE_VOLTAGE.controlword
        self._previous = self._controlword
        self._commanded: Optional[int] = None
        self._state = state
        self._statusword: Optional[int] = self._coded_statusword()

    def forget_home(self) -> None:
        """Not homed, as AxisDrive does (no scaling here)."""
        self.homed = False

    def label(self) -> str:
        """Name the drive as AxisDrive does."""
        return f'{self.name} (node {self.node_id})'

    @property
    def state(self) -> State:
        """The CiA 402 state, after the last commanded transition."""
        self._take_command()
        return self._state

    @property
    def statusword(self) -> Optional[int]:
        """The statusword of the state (bit 12 set in OPERATION ENABLED), None: none yet."""
        self._take_command()
        return self._statusword

    @statusword.setter
    def statusword(self, value: Optional[int]) -> None:
        self._statusword = value

    def _coded_statusword(self) -> int:
        enabled = self._state is State.OPERATION_ENABLED
        bits = STATE_STATUSWORD[self._state] | self._extra_bits
        if enabled and self.mode_display == OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
            bits |= StatusBit.CSP_DRIVE_FOLLOWS_TARGET
        if enabled and self.mode_display == OperationMode.HOMING and self._homes \
                and self._controlword & ControlBit.HOMING_START:
            bits |= StatusBit.HOMING_ATTAINED | StatusBit.TARGET_REACHED
        return bits

    def _take_command(self) -> None:
        if self._commanded is None:
            return
        value, self._commanded = self._commanded, None
        transition = cia402.transition_for(self._state, value, self._previous)
        if transition is None or transition.command in self._refuse:
            self._statusword = self._coded_statusword()
            return
        if transition.command is self._fault_on:
            self._state = State.FAULT
            self.last_emcy = EmcyRecord(0x2310, 0x03, b'', 0.0)
        else:
            self.transitions.append(transition.number)
            self._state = transition.target
        self._statusword = self._coded_statusword()

    @property
    def controlword(self) -> int:
        """The last controlword the walker commanded."""
        return self._controlword

    @controlword.setter
    def controlword(self, value: int) -> None:
        self._take_command()
        self._previous, self._controlword = self._controlword, value
        self._commanded = value

    def hold_position(self) -> None:
        """Count the holds (the target set to the actual position)."""
        self.held += 1

    def sdo_write(self, index: int, subindex: int, value: int) -> None:
        """Record a write; 0x6060 changes the mode display."""
        self.sdo_writes.append((index, subindex, value))
        if index == cia402.OD_MODES_OF_OPERATION:
            self.mode_display = value

    def sdo_read(self, index: int, subindex: int = 0) -> int:
        """Answer the mode display and the error code."""
        if index == cia402.OD_MODES_OF_OPERATION_DISPLAY:
            return self.mode_display
        if index == cia402.OD_ERROR_CODE:
            return self.error_code
        raise KeyError(index)


@contextlib.contextmanager
def cycles(core: SystemCore, period: float = 0.005) -> Iterator[None]:
    """Count SYNC cycles on ``core`` every ``period`` [s] while the block runs."""
    done = threading.Event()

    def tick() -> None:
        while not done.wait(period):
            with core.lock:
                core.cycle_count += 1
                core.changed.notify_all()

    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


@pytest.fixture
def walker() -> StateWalker:
    """Return a walker over a fresh core of the test configuration."""
    return StateWalker(SystemCore(fixed_servo_config()))


def test_walk_to_operation_enabled_takes_transitions_2_3_4(walker: StateWalker) -> None:
    """From SWITCH ON DISABLED each drive is walked 2 -> 3 -> 4, one command at a time."""
    drives = [StandInDrive(1), StandInDrive(2, state=State.READY_TO_SWITCH_ON)]
    walker.walk(drives, State.OPERATION_ENABLED, WALK_TIMEOUT_S)
    assert [d.state for d in drives] == [State.OPERATION_ENABLED] * 2
    assert drives[0].transitions == [2, 3, 4]
    assert drives[1].transitions == [3, 4]


def test_walk_back_to_switched_on_is_transition_5(walker: StateWalker) -> None:
    """Disabling an enabled drive takes transition 5 only."""
    drive = StandInDrive(1, state=State.OPERATION_ENABLED)
    walker.walk([drive], State.SWITCHED_ON, WALK_TIMEOUT_S)
    assert drive.state is State.SWITCHED_ON and drive.transitions == [5]


def test_a_drive_at_the_goal_gets_no_command(walker: StateWalker) -> None:
    """A walk to the state a drive is in leaves its controlword alone."""
    drive = StandInDrive(1, state=State.SWITCHED_ON)
    before = drive.controlword
    walker.walk([drive], State.SWITCHED_ON, WALK_TIMEOUT_S)
    assert drive.controlword == before and drive.transitions == []


def test_fault_reset_walk_takes_transition_15_first(walker: StateWalker) -> None:
    """With allow_fault_reset a drive in FAULT is reset (15), then walked 2 -> 3."""
    drive = StandInDrive(1, state=State.FAULT)
    walker.walk([drive], State.SWITCHED_ON, WALK_TIMEOUT_S, allow_fault_reset=True)
    assert drive.transitions == [15, 2, 3] and drive.state is State.SWITCHED_ON


def test_a_drive_in_fault_is_refused_without_fault_reset(walker: StateWalker) -> None:
    """Without allow_fault_reset a drive in FAULT raises DriveFaultError naming it."""
    drive = StandInDrive(2, state=State.FAULT)
    with pytest.raises(DriveFaultError, match=r'y2 \(node 2\) is in FAULT') as info:
        walker.walk([drive], State.SWITCHED_ON, WALK_TIMEOUT_S)
    assert info.value.node_id == 2 and drive.transitions == []


def test_a_fault_during_the_walk_ends_it(walker: StateWalker) -> None:
    """A drive that faults on transition 3 ends the walk with its EMCY code, no more commands."""
    drive = StandInDrive(3, fault_on=Command.SWITCH_ON)
    with pytest.raises(DriveFaultError, match='reset the fault first') as info:
        walker.walk([drive], State.OPERATION_ENABLED, WALK_TIMEOUT_S)
    assert info.value.node_id == 3 and info.value.emcy_code == 0x2310
    assert '2310' in str(info.value)
    assert drive.transitions == [2] and drive.state is State.FAULT


def test_a_refused_transition_4_times_out_naming_the_drive_and_the_cause(
        walker: StateWalker) -> None:
    """Safe torque off (transition 4 ignored, no voltage): DriveTimeoutError says why."""
    ok = StandInDrive(1)
    stuck = StandInDrive(2, refuse={Command.ENABLE_OPERATION}, voltage=False)
    with pytest.raises(DriveTimeoutError) as info:
        walker.walk([ok, stuck], State.OPERATION_ENABLED, STUCK_TIMEOUT_S)
    message = str(info.value)
    assert info.value.node_id == 2 and info.value.axis == 'y2'
    assert 'y2 (node 2) did not reach OPERATION ENABLED' in message
    assert 'stuck in SWITCHED ON' in message and 'transition 4 refused' in message
    assert 'no power-stage voltage' in message
    assert ok.state is State.OPERATION_ENABLED


def test_a_drive_under_local_control_is_refused(walker: StateWalker) -> None:
    """Statusword bit 9 "remote" = 0: DriveError, and no command is sent."""
    drive = StandInDrive(1, remote=False)
    with pytest.raises(DriveError, match='under local control'):
        walker.walk([drive], State.SWITCHED_ON, WALK_TIMEOUT_S)
    assert drive.transitions == []


def test_a_drive_no_longer_configured_is_refused(walker: StateWalker) -> None:
    """A drive that left the exchanging phases (e.g. it rebooted) ends the walk."""
    drive = StandInDrive(1)
    drive.phase = Phase.ABSENT
    with pytest.raises(DriveError, match='no longer configured'):
        walker.walk([drive], State.SWITCHED_ON, WALK_TIMEOUT_S)


def test_a_quick_stop_since_the_start_interrupts_the_walk(walker: StateWalker) -> None:
    """A quick stop (a new stop generation) ends the walk before any command."""
    drive = StandInDrive(1)
    since = walker.core.stop_generation
    walker.core.stop_generation += 1
    with pytest.raises(QuickStopInterruptError, match='interrupted by a quick stop'):
        walker.walk([drive], State.OPERATION_ENABLED, WALK_TIMEOUT_S, since=since)
    assert drive.transitions == []


def test_enable_confirms_the_mode_holds_and_waits_for_bit_12(walker: StateWalker) -> None:
    """enable(): mode display read, position held, OPERATION ENABLED, following the target."""
    drives = [StandInDrive(1), StandInDrive(2)]
    walker.enable(drives, deadline=time.monotonic() + WALK_TIMEOUT_S)
    assert all(d.state is State.OPERATION_ENABLED and d.held == 1 for d in drives)
    assert all(d.statusword & StatusBit.CSP_DRIVE_FOLLOWS_TARGET for d in drives)


def test_set_mode_writes_0x6060_and_waits_for_the_display(walker: StateWalker) -> None:
    """set_mode writes the mode and takes it once 0x6061 shows it."""
    drive = StandInDrive(1)
    walker.set_mode(drive, OperationMode.HOMING, WALK_TIMEOUT_S)
    assert drive.sdo_writes == [(cia402.OD_MODES_OF_OPERATION, 0, int(OperationMode.HOMING))]
    assert drive.mode is OperationMode.HOMING


def test_a_mode_the_display_never_shows_times_out(walker: StateWalker) -> None:
    """A mode display that stays on another mode: DriveTimeoutError naming 0x6061."""
    drive = StandInDrive(1)
    drive.mode_display = int(OperationMode.HOMING)
    with pytest.raises(DriveTimeoutError, match='0x6061 shows 6, not 8') as info:
        walker.confirm_mode(drive, OperationMode.CYCLIC_SYNCHRONOUS_POSITION, SHORT_TIMEOUT_S)
    assert info.value.node_id == 1


def test_with_error_code_adds_0x603f_of_a_drive_still_in_fault() -> None:
    """A reset that leaves a drive in FAULT reports its error code 0x603F."""
    drive = StandInDrive(1, state=State.FAULT)
    error = with_error_code(drive, DriveTimeoutError('reset failed', node_id=1))
    assert isinstance(error, DriveFaultError) and error.emcy_code == 0x7300
    assert '0x603F = 0x7300' in str(error)
    healthy = StandInDrive(2)
    original = DriveTimeoutError('reset failed', node_id=2)
    assert with_error_code(healthy, original) is original


def test_stuck_hint_names_what_the_statusword_shows() -> None:
    """The hint for a drive still initialising, and for one without a statusword."""
    drive = StandInDrive(1, state=State.NOT_READY_TO_SWITCH_ON)
    assert 'still initialising' in stuck_hint(drive, State.SWITCHED_ON)
    drive.statusword = None
    assert stuck_hint(drive, State.SWITCHED_ON) == '; no statusword received'


def test_homing_runs_in_mode_6_and_ends_switched_on_in_mode_8(walker: StateWalker) -> None:
    """run_homing: mode 6, transition 4, homing start; leave_homing: 5, mode 8, homed."""
    drive = StandInDrive(1, state=State.SWITCHED_ON)
    with cycles(walker.core):
        walker.run_homing([drive], WALK_TIMEOUT_S, walker.core.stop_generation)
        assert drive.controlword & ControlBit.HOMING_START and not drive.homed
        walker.leave_homing([drive])
    modes = [value for index, _, value in drive.sdo_writes
             if index == cia402.OD_MODES_OF_OPERATION]
    assert modes == [int(OperationMode.HOMING), int(OperationMode.CYCLIC_SYNCHRONOUS_POSITION)]
    assert drive.transitions == [4, 5] and drive.state is State.SWITCHED_ON
    assert drive.homed and drive.mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION


def test_homing_not_attained_times_out_naming_the_drive(walker: StateWalker) -> None:
    """A drive that never reports homing attained: DriveTimeoutError naming it."""
    drives = [StandInDrive(1, state=State.SWITCHED_ON),
              StandInDrive(3, state=State.SWITCHED_ON, homes=False)]
    with cycles(walker.core), \
            pytest.raises(DriveTimeoutError, match=r'y3 \(node 3\): homing not attained') as info:
        walker.run_homing(drives, SHORT_TIMEOUT_S, walker.core.stop_generation)
    assert info.value.node_id == 3 and not drives[1].homed
