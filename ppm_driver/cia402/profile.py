"""The CiA 402 drive profile: states, controlword commands, modes and the transition table.

Shared by the master (:mod:`ppm_driver.servo`) and the simulated drives
(:mod:`ppm_driver.fake_drives`), so both read the standard the same way.  Object indices
and bit numbers are those of CiA 402 (IEC 61800-7-201); the transition numbers are those of
its state-machine figure.
"""

import enum
import functools
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

# Object dictionary indices used by this package (CiA 301 communication, CiA 402 drive).
OD_DEVICE_TYPE = 0x1000
OD_ERROR_REGISTER = 0x1001
OD_CONSUMER_HEARTBEAT_TIME = 0x1016
OD_PRODUCER_HEARTBEAT_TIME = 0x1017
OD_ERROR_CODE = 0x603F
OD_CONTROLWORD = 0x6040
OD_STATUSWORD = 0x6041
OD_QUICK_STOP_OPTION_CODE = 0x605A
OD_MODES_OF_OPERATION = 0x6060
OD_MODES_OF_OPERATION_DISPLAY = 0x6061
OD_POSITION_ACTUAL_VALUE = 0x6064
OD_FOLLOWING_ERROR_WINDOW = 0x6065
OD_FOLLOWING_ERROR_TIMEOUT = 0x6066
OD_VELOCITY_ACTUAL_VALUE = 0x606C
OD_TARGET_POSITION = 0x607A
OD_HOME_OFFSET = 0x607C
OD_SOFTWARE_POSITION_LIMIT = 0x607D
OD_MAX_PROFILE_VELOCITY = 0x607F
OD_QUICK_STOP_DECELERATION = 0x6085
OD_SI_UNIT_VELOCITY = 0x60A9
OD_HOMING_METHOD = 0x6098
OD_HOMING_SPEEDS = 0x6099
OD_HOMING_ACCELERATION = 0x609A
OD_INTERPOLATION_TIME_PERIOD = 0x60C2
OD_MAX_ACCELERATION = 0x60C5
OD_FOLLOWING_ERROR_ACTUAL_VALUE = 0x60F4
OD_SUPPORTED_DRIVE_MODES = 0x6502

#: Low 16 bits of the device type 0x1000 of a CiA 402 drive.
DEVICE_PROFILE_402 = 402

#: Quick stop option code 0x605A = 2: slow down on the quick stop ramp, then switch on disabled.
QUICK_STOP_OPTION_RAMP_THEN_DISABLE = 2


class State(enum.Enum):
    """The states of the CiA 402 power drive system state machine."""

    START = 'START'
    NOT_READY_TO_SWITCH_ON = 'NOT READY TO SWITCH ON'
    SWITCH_ON_DISABLED = 'SWITCH ON DISABLED'
    READY_TO_SWITCH_ON = 'READY TO SWITCH ON'
    SWITCHED_ON = 'SWITCHED ON'
    OPERATION_ENABLED = 'OPERATION ENABLED'
    QUICK_STOP_ACTIVE = 'QUICK STOP ACTIVE'
    FAULT_REACTION_ACTIVE = 'FAULT REACTION ACTIVE'
    FAULT = 'FAULT'
    UNKNOWN = 'UNKNOWN'


#: The states a drive is in on a fault (fault reaction active, then fault).
FAULT_STATES: Tuple[State, ...] = (State.FAULT_REACTION_ACTIVE, State.FAULT)

# Statusword 0x6041 (mask, value) for each state, CiA 402 table "state coding".
STATUSWORD_STATE_CODING: Tuple[Tuple[State, int, int], ...] = (
    (State.NOT_READY_TO_SWITCH_ON, 0x4F, 0x00),
    (State.SWITCH_ON_DISABLED, 0x4F, 0x40),
    (State.READY_TO_SWITCH_ON, 0x6F, 0x21),
    (State.SWITCHED_ON, 0x6F, 0x23),
    (State.OPERATION_ENABLED, 0x6F, 0x27),
    (State.QUICK_STOP_ACTIVE, 0x6F, 0x07),
    (State.FAULT_REACTION_ACTIVE, 0x4F, 0x0F),
    (State.FAULT, 0x4F, 0x08),
)

#: Statusword bits that encode each state (the value of the coding above with bit 5 set
#: for the states that have quick stop not active).
STATE_STATUSWORD: Dict[State, int] = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021,
    State.SWITCHED_ON: 0x0023,
    State.OPERATION_ENABLED: 0x0027,
    State.QUICK_STOP_ACTIVE: 0x0007,
    State.FAULT_REACTION_ACTIVE: 0x000F,
    State.FAULT: 0x0008,
}


class StatusBit(enum.IntEnum):
    """Statusword 0x6041 bit masks (CiA 402); bits 12 and 13 depend on the mode."""

    READY_TO_SWITCH_ON = 1 << 0
    SWITCHED_ON = 1 << 1
    OPERATION_ENABLED = 1 << 2
    FAULT = 1 << 3
    VOLTAGE_ENABLED = 1 << 4
    QUICK_STOP = 1 << 5
    SWITCH_ON_DISABLED = 1 << 6
    WARNING = 1 << 7
    REMOTE = 1 << 9
    TARGET_REACHED = 1 << 10
    INTERNAL_LIMIT_ACTIVE = 1 << 11
    # Mode specific: homing (mode 6) and cyclic synchronous position (mode 8).
    HOMING_ATTAINED = 1 << 12
    HOMING_ERROR = 1 << 13
    CSP_DRIVE_FOLLOWS_TARGET = 1 << 12   # mode 8: 0 = target position ignored
    CSP_FOLLOWING_ERROR = 1 << 13


class ControlBit(enum.IntEnum):
    """Controlword 0x6040 bit masks (CiA 402)."""

    SWITCH_ON = 1 << 0
    ENABLE_VOLTAGE = 1 << 1
    QUICK_STOP = 1 << 2            # active low: 0 commands a quick stop
    ENABLE_OPERATION = 1 << 3
    HOMING_START = 1 << 4          # mode 6: operation start
    FAULT_RESET = 1 << 7
    HALT = 1 << 8


class Command(enum.Enum):
    """Device control commands: (controlword to send, mask, value that identifies it).

    Identification follows CiA 402's "command coding" table (bits 7, 3, 2, 1, 0).
    ``FAULT_RESET`` acts on the rising edge of bit 7.
    """

    SHUTDOWN = (0x0006, 0x0087, 0x0006)
    SWITCH_ON = (0x0007, 0x008F, 0x0007)
    SWITCH_ON_AND_ENABLE = (0x000F, 0x008F, 0x000F)
    DISABLE_VOLTAGE = (0x0000, 0x0082, 0x0000)
    QUICK_STOP = (0x0002, 0x0086, 0x0002)
    DISABLE_OPERATION = (0x0007, 0x008F, 0x0007)
    ENABLE_OPERATION = (0x000F, 0x008F, 0x000F)
    FAULT_RESET = (0x0080, 0x0080, 0x0080)

    @property
    def controlword(self) -> int:
        """Controlword value that issues this command."""
        return self.value[0]

    def matches(self, controlword: int) -> bool:
        """Return whether ``controlword`` encodes this command."""
        _, mask, value = self.value
        return controlword & mask == value


class OperationMode(enum.IntEnum):
    """Modes of operation 0x6060 / 0x6061 used here (CiA 402)."""

    NO_MODE = 0
    PROFILE_POSITION = 1
    HOMING = 6
    CYCLIC_SYNCHRONOUS_POSITION = 8


@dataclass(frozen=True)
class Transition:
    """One transition of the CiA 402 state machine, numbered as in the standard."""

    number: int
    source: State
    target: State
    command: Optional[Command]   # None: automatic (taken by the drive itself)


# The CiA 402 state machine.  Transitions 13 (any state -> fault reaction active, on a fault)
# and 0/1/14 are taken by the drive itself.
TRANSITIONS: Tuple[Transition, ...] = (
    Transition(0, State.START, State.NOT_READY_TO_SWITCH_ON, None),
    Transition(1, State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED, None),
    Transition(2, State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, Command.SHUTDOWN),
    Transition(3, State.READY_TO_SWITCH_ON, State.SWITCHED_ON, Command.SWITCH_ON),
    Transition(4, State.SWITCHED_ON, State.OPERATION_ENABLED, Command.ENABLE_OPERATION),
    Transition(5, State.OPERATION_ENABLED, State.SWITCHED_ON, Command.DISABLE_OPERATION),
    Transition(6, State.SWITCHED_ON, State.READY_TO_SWITCH_ON, Command.SHUTDOWN),
    Transition(7, State.READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED, Command.DISABLE_VOLTAGE),
    Transition(7, State.READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED, Command.QUICK_STOP),
    Transition(8, State.OPERATION_ENABLED, State.READY_TO_SWITCH_ON, Command.SHUTDOWN),
    Transition(9, State.OPERATION_ENABLED, State.SWITCH_ON_DISABLED, Command.DISABLE_VOLTAGE),
    Transition(10, State.SWITCHED_ON, State.SWITCH_ON_DISABLED, Command.DISABLE_VOLTAGE),
    Transition(10, State.SWITCHED_ON, State.SWITCH_ON_DISABLED, Command.QUICK_STOP),
    Transition(11, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, Command.QUICK_STOP),
    Transition(12, State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED, None),
    Transition(12, State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED, Command.DISABLE_VOLTAGE),
    Transition(14, State.FAULT_REACTION_ACTIVE, State.FAULT, None),
    Transition(15, State.FAULT, State.SWITCH_ON_DISABLED, Command.FAULT_RESET),
    Transition(16, State.QUICK_STOP_ACTIVE, State.OPERATION_ENABLED, Command.ENABLE_OPERATION),
)

#: Transition 13: from any state to FAULT REACTION ACTIVE when the drive detects a fault.
FAULT_TRANSITION_NUMBER = 13

# Commands are checked in this order when decoding a controlword, most specific first
# (SWITCH_ON and DISABLE_OPERATION share a coding; the state tells them apart).
_DECODE_ORDER = (Command.FAULT_RESET, Command.ENABLE_OPERATION, Command.SWITCH_ON,
                 Command.SHUTDOWN, Command.QUICK_STOP, Command.DISABLE_VOLTAGE)


def state_from_statusword(statusword: int) -> State:
    """Decode the CiA 402 state from a statusword 0x6041."""
    for state, mask, value in STATUSWORD_STATE_CODING:
        if statusword & mask == value:
            return state
    return State.UNKNOWN


def commands_in(controlword: int) -> List[Command]:
    """Return every command a controlword encodes (several share one coding)."""
    return [command for command in Command if command.matches(controlword)]


def transition_for(state: State, controlword: int,
                   previous_controlword: int = 0) -> Optional[Transition]:
    """Return the transition a drive in ``state`` takes on ``controlword``, or None.

    Used by the fake drive.  Fault reset needs a rising edge of bit 7, so the previous
    controlword is needed as well.
    """
    rising_fault_reset = bool(controlword & ControlBit.FAULT_RESET
                              and not previous_controlword & ControlBit.FAULT_RESET)
    return _transition_for(state, controlword, rising_fault_reset)


@functools.lru_cache(maxsize=1024)
def _transition_for(state: State, controlword: int,
                    rising_fault_reset: bool) -> Optional[Transition]:
    for command in _DECODE_ORDER:
        if not command.matches(controlword):
            continue
        if command is Command.FAULT_RESET and not rising_fault_reset:
            continue
        for transition in TRANSITIONS:
            if transition.source is state and transition.command in _aliases(command):
                return transition
    return None


def _aliases(command: Command) -> Tuple[Command, ...]:
    """Commands with the same coding as ``command`` (switch on == disable operation, ...)."""
    if command in (Command.SWITCH_ON, Command.DISABLE_OPERATION):
        return (Command.SWITCH_ON, Command.DISABLE_OPERATION)
    if command in (Command.ENABLE_OPERATION, Command.SWITCH_ON_AND_ENABLE):
        return (Command.ENABLE_OPERATION, Command.SWITCH_ON_AND_ENABLE)
    return (command,)


# The path the master walks towards a goal state, one commanded transition at a time.
_PATH_TO_SWITCHED_ON: Dict[State, int] = {
    State.SWITCH_ON_DISABLED: 2,
    State.READY_TO_SWITCH_ON: 3,
    State.OPERATION_ENABLED: 5,
    State.QUICK_STOP_ACTIVE: 12,
    State.FAULT: 15,
}
_PATH_TO_OPERATION_ENABLED: Dict[State, int] = {
    State.SWITCH_ON_DISABLED: 2,
    State.READY_TO_SWITCH_ON: 3,
    State.SWITCHED_ON: 4,
}
_PATH_TO_SWITCH_ON_DISABLED: Dict[State, int] = {
    State.READY_TO_SWITCH_ON: 7,
    State.SWITCHED_ON: 10,
    State.OPERATION_ENABLED: 9,
    State.QUICK_STOP_ACTIVE: 12,
    State.FAULT: 15,
}
_PATHS: Dict[State, Dict[State, int]] = {
    State.SWITCHED_ON: _PATH_TO_SWITCHED_ON,
    State.OPERATION_ENABLED: _PATH_TO_OPERATION_ENABLED,
    State.SWITCH_ON_DISABLED: _PATH_TO_SWITCH_ON_DISABLED,
}


def next_transition(current: State, goal: State) -> Optional[Transition]:
    """Return the next commanded transition from ``current`` towards ``goal``.

    Returns None when ``current`` is ``goal``.  Raises ``KeyError`` when the goal is not one
    the master drives to (switch on disabled, switched on, operation enabled) or there is no
    commanded way from ``current`` (e.g. not ready to switch on: the drive moves on its own).
    """
    if current is goal:
        return None
    number = _PATHS[goal][current]
    for transition in TRANSITIONS:
        if (transition.number == number and transition.source is current
                and transition.command is not None):
            return transition
    raise KeyError(f'no transition {number} from {current.value}')
