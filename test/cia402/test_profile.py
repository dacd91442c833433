"""The CiA 402 tables: statusword decoding, controlword commands, the transition table."""

import pytest

from ppm_driver import cia402
from ppm_driver.cia402.profile import Command, State

# CiA 402 (IEC 61800-7-201) state machine, written out here independently of the module.
STANDARD_TRANSITIONS = {
    (0, State.START, State.NOT_READY_TO_SWITCH_ON),
    (1, State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED),
    (2, State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON),
    (3, State.READY_TO_SWITCH_ON, State.SWITCHED_ON),
    (4, State.SWITCHED_ON, State.OPERATION_ENABLED),
    (5, State.OPERATION_ENABLED, State.SWITCHED_ON),
    (6, State.SWITCHED_ON, State.READY_TO_SWITCH_ON),
    (7, State.READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED),
    (8, State.OPERATION_ENABLED, State.READY_TO_SWITCH_ON),
    (9, State.OPERATION_ENABLED, State.SWITCH_ON_DISABLED),
    (10, State.SWITCHED_ON, State.SWITCH_ON_DISABLED),
    (11, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE),
    (12, State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED),
    (14, State.FAULT_REACTION_ACTIVE, State.FAULT),
    (15, State.FAULT, State.SWITCH_ON_DISABLED),
    (16, State.QUICK_STOP_ACTIVE, State.OPERATION_ENABLED),
}

# Statusword examples as a drive sends them (with voltage enabled, remote, mode bits).
STATUSWORDS = [
    (0x0000, State.NOT_READY_TO_SWITCH_ON),
    (0x0250, State.SWITCH_ON_DISABLED),
    (0x0231, State.READY_TO_SWITCH_ON),
    (0x0233, State.SWITCHED_ON),
    (0x1237, State.OPERATION_ENABLED),
    (0x0217, State.QUICK_STOP_ACTIVE),
    (0x021F, State.FAULT_REACTION_ACTIVE),
    (0x0218, State.FAULT),
    (0x0001, State.UNKNOWN),
]


@pytest.mark.parametrize('statusword, state', STATUSWORDS)
def test_statusword_decodes_to_state(statusword: int, state: State) -> None:
    """Each state's coding is recognised whatever the other bits say."""
    assert cia402.state_from_statusword(statusword) is state


def test_state_codings_round_trip() -> None:
    """The statusword the fake builds for a state decodes to that state."""
    for state, word in cia402.STATE_STATUSWORD.items():
        assert cia402.state_from_statusword(word) is state


def test_table_carries_the_standard_numbers() -> None:
    """Every (number, source, target) of the table is CiA 402's, and all are there."""
    table = {(t.number, t.source, t.target) for t in cia402.TRANSITIONS}
    assert table == STANDARD_TRANSITIONS


@pytest.mark.parametrize('command, controlword', [
    (Command.SHUTDOWN, 0x0006), (Command.SWITCH_ON, 0x0007),
    (Command.ENABLE_OPERATION, 0x000F), (Command.DISABLE_VOLTAGE, 0x0000),
    (Command.QUICK_STOP, 0x0002), (Command.DISABLE_OPERATION, 0x0007),
    (Command.FAULT_RESET, 0x0080)])
def test_controlword_values(command: Command, controlword: int) -> None:
    """Controlwords are those of CiA 402's command coding and decode to the command."""
    assert command.controlword == controlword
    assert command.matches(controlword)
    assert command in cia402.commands_in(controlword)


@pytest.mark.parametrize('state, controlword, previous, number', [
    (State.SWITCH_ON_DISABLED, 0x0006, 0x0000, 2),
    (State.READY_TO_SWITCH_ON, 0x0007, 0x0006, 3),
    (State.SWITCHED_ON, 0x000F, 0x0007, 4),
    (State.OPERATION_ENABLED, 0x0007, 0x000F, 5),
    (State.SWITCHED_ON, 0x0006, 0x0007, 6),
    (State.READY_TO_SWITCH_ON, 0x0000, 0x0006, 7),
    (State.OPERATION_ENABLED, 0x0006, 0x000F, 8),
    (State.OPERATION_ENABLED, 0x0000, 0x000F, 9),
    (State.SWITCHED_ON, 0x0002, 0x0007, 10),
    (State.OPERATION_ENABLED, 0x0002, 0x000F, 11),
    (State.FAULT, 0x0080, 0x0000, 15),
    (State.QUICK_STOP_ACTIVE, 0x000F, 0x0002, 16),
    (State.OPERATION_ENABLED, 0x001F, 0x000F, None),   # homing start: no state change
    (State.FAULT, 0x0080, 0x0080, None),               # no rising edge of bit 7
    (State.SWITCH_ON_DISABLED, 0x000F, 0x0000, None),  # enable needs switched on first
])
def test_transition_for_controlword(state: State, controlword: int, previous: int,
                                    number: object) -> None:
    """A drive in ``state`` takes the standard transition for the controlword (or none)."""
    transition = cia402.transition_for(state, controlword, previous)
    assert (transition.number if transition else None) == number


@pytest.mark.parametrize('goal', [State.SWITCHED_ON, State.OPERATION_ENABLED,
                                  State.SWITCH_ON_DISABLED])
def test_master_paths_reach_goal(goal: State) -> None:
    """Following next_transition from every state the master can leave reaches the goal."""
    starts = [State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON,
              State.OPERATION_ENABLED]
    if goal is not State.OPERATION_ENABLED:
        starts += [State.QUICK_STOP_ACTIVE, State.FAULT]
    for start in starts:
        state, steps = start, 0
        while (transition := cia402.next_transition(state, goal)) is not None:
            assert transition.source is state and transition.command is not None
            state, steps = transition.target, steps + 1
            assert steps <= 4
        assert state is goal


def test_no_commanded_way_out_of_fault_to_enabled() -> None:
    """Enabling from FAULT needs an explicit fault reset: there is no direct path."""
    with pytest.raises(KeyError):
        cia402.next_transition(State.FAULT, State.OPERATION_ENABLED)
