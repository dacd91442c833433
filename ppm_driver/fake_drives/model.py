"""The CiA 402 state machine and the slider of one fake drive (no bus involved).

Units inside: counts, counts/s, counts/s^2, seconds.  Velocity and acceleration parameters
are kept as written (in the profile's units) and converted when used.  A parameter whose
object the drive lacks, or which its file gives no value, takes its :data:`NEUTRAL_VALUES`
entry: no limit, no ramp, no homing offset, no master to watch.

In cyclic synchronous position mode the slider follows the target within the velocity
(0x607F) and acceleration (0x60C5) limits, clamped to the software position limits (0x607D;
a range without room, such as EPOS4's factory 0 and 0, is no limit) and to its mechanical
stroke; quick stop and fault reaction ramp down with 0x6085 (quick stop option 0x605A: 0
stops at once, 1..4 then SWITCH ON DISABLED, 5..8 stay in QUICK STOP ACTIVE); homing (mode 6)
supports methods 35/37 (the current position becomes the home offset 0x607C) and 17/18
(negative/positive limit switch, here a switch at a fixed physical position), after which the
position actual value is the home offset.  The following error (0x60F4) trips a fault (EMCY
0x8611) when it stays above the window 0x6065 for the time 0x6066.  Without an interpolation
period 0x60C2 the model steps by the SYNC period the drive measures.
"""

import math
import random
from typing import Dict, List, Mapping, Optional, Tuple

from ppm_driver import cia402
from ppm_driver.cia402.profile import ControlBit, OperationMode, State, StatusBit

from ppm_driver.fake_drives.profiles import DriveProfile

#: Cycles a "current position" homing (methods 35, 37) takes.
HOMING_SETTLE_CYCLES = 5
#: Default stroke of the fake slider [counts] (+-1 m at 1 count/um).
DEFAULT_STROKE_COUNTS = (-1_000_000, 1_000_000)
#: Commanded transitions that take the profile's state delay; the others (disable voltage,
#: quick stop) are immediate, as a drive's safety reactions are.
DELAYED_TRANSITIONS = frozenset({2, 3, 4, 5, 6, 8, 15, 16})

# Error register 0x1001 bits (CiA 301).
ERROR_REGISTER_GENERIC = 0x01
ERROR_REGISTER_CURRENT = 0x02
ERROR_REGISTER_COMMUNICATION = 0x10
ERROR_REGISTER_PROFILE = 0x20

EMCY_FOLLOWING_ERROR = 0x8611

#: Parameters in the profile's velocity unit, and in its acceleration unit.
VELOCITY_PARAMETERS = frozenset({(cia402.OD_MAX_PROFILE_VELOCITY, 0),
                                 (cia402.OD_HOMING_SPEEDS, 1), (cia402.OD_HOMING_SPEEDS, 2)})
ACCELERATION_PARAMETERS = frozenset({(cia402.OD_MAX_ACCELERATION, 0),
                                     (cia402.OD_QUICK_STOP_DECELERATION, 0),
                                     (cia402.OD_HOMING_ACCELERATION, 0)})
#: Every parameter the model uses, (index, sub-index).
PARAMETERS = tuple(sorted(VELOCITY_PARAMETERS | ACCELERATION_PARAMETERS | {
    (cia402.OD_FOLLOWING_ERROR_WINDOW, 0), (cia402.OD_FOLLOWING_ERROR_TIMEOUT, 0),
    (cia402.OD_HOME_OFFSET, 0), (cia402.OD_HOMING_METHOD, 0),
    (cia402.OD_QUICK_STOP_OPTION_CODE, 0), (cia402.OD_SOFTWARE_POSITION_LIMIT, 1),
    (cia402.OD_SOFTWARE_POSITION_LIMIT, 2), (cia402.OD_INTERPOLATION_TIME_PERIOD, 1),
    (cia402.OD_INTERPOLATION_TIME_PERIOD, 2), (cia402.OD_CONSUMER_HEARTBEAT_TIME, 1)}))

_NO_LIMIT_U32 = 0xFFFFFFFF
#: Value of each parameter for a drive without the object or without a value for it: limits
#: off (velocity, acceleration, software limits), quick stop and homing ramps that stop
#: within one cycle, the following error window off (CiA 402: 0xFFFFFFFF), quick stop option
#: 2 (CiA 402's default: ramp, then SWITCH ON DISABLED), no homing method (0) and homing
#: offset 0, no interpolation period (then the SYNC period the drive measures), no master
#: heartbeat consumed.
NEUTRAL_VALUES: Dict[Tuple[int, int], int] = {
    (cia402.OD_MAX_PROFILE_VELOCITY, 0): _NO_LIMIT_U32,
    (cia402.OD_MAX_ACCELERATION, 0): _NO_LIMIT_U32,
    (cia402.OD_QUICK_STOP_DECELERATION, 0): _NO_LIMIT_U32,
    (cia402.OD_HOMING_ACCELERATION, 0): _NO_LIMIT_U32,
    (cia402.OD_HOMING_SPEEDS, 1): 0, (cia402.OD_HOMING_SPEEDS, 2): 0,
    (cia402.OD_FOLLOWING_ERROR_WINDOW, 0): _NO_LIMIT_U32,
    (cia402.OD_FOLLOWING_ERROR_TIMEOUT, 0): 0,
    (cia402.OD_HOME_OFFSET, 0): 0, (cia402.OD_HOMING_METHOD, 0): 0,
    (cia402.OD_QUICK_STOP_OPTION_CODE, 0): cia402.QUICK_STOP_OPTION_RAMP_THEN_DISABLE,
    (cia402.OD_SOFTWARE_POSITION_LIMIT, 1): -(1 << 31),
    (cia402.OD_SOFTWARE_POSITION_LIMIT, 2): (1 << 31) - 1,
    (cia402.OD_INTERPOLATION_TIME_PERIOD, 1): 0, (cia402.OD_INTERPOLATION_TIME_PERIOD, 2): -3,
    (cia402.OD_CONSUMER_HEARTBEAT_TIME, 1): 0,
}
#: Interpolation period used before the drive has measured the SYNC period [s].
DEFAULT_PERIOD_S = 0.001


def signed(value: int, bits: int) -> int:
    """Interpret an unsigned ``bits``-wide value as two's complement."""
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


class DriveModel:
    """State machine, parameters and motion of one fake drive (guarded by its node's lock).

    :param profile: how strictly it behaves.
    :param defaults: the object dictionary's default value of each of :data:`PARAMETERS`
        (in the drive's units), None or missing for :data:`NEUTRAL_VALUES`.
    :param initial_position: physical slider position at power-on [counts].
    :param stroke: mechanical end stops (low, high) [counts].
    :param home_switch: physical position of the homing switch [counts].
    :param seed: seed of the state-delay randomness (reproducible runs).
    """

    def __init__(self, profile: DriveProfile, defaults: Mapping[Tuple[int, int], int],
                 initial_position: int, stroke: Tuple[int, int], home_switch: int,
                 seed: int) -> None:
        self.profile = profile
        self._defaults = {key: NEUTRAL_VALUES[key] if defaults.get(key) is None
                          else defaults[key] for key in PARAMETERS}
        self.sync_period = 0.0          # SYNC period the drive measured [s]; 0: not yet
        self._random = random.Random(seed)
        self.stroke = stroke
        self.home_switch = home_switch
        self.physical = float(initial_position)
        self.refuse_enable = False
        self.local_control = False
        self.emcys: List[Tuple[int, int]] = []      # (code, error register) to be sent
        self.reset()

    # ------------------------------------------------------------------------------------
    # Reset and parameters

    def reset(self) -> None:
        """Application reset: state NOT READY TO SWITCH ON, parameters to their defaults."""
        self.state = State.NOT_READY_TO_SWITCH_ON
        self.controlword = 0
        self.mode = OperationMode.NO_MODE
        self._mode_requested: Optional[Tuple[int, float]] = None   # (mode, due time)
        self._pending: Optional[Tuple[cia402.Transition, float]] = None
        self.target = round(self.physical)
        self._previous_target = self.target
        self.velocity = 0.0
        self.encoder_offset = 0
        self.error_code = 0
        self.error_register = 0
        self._following_error_time = 0.0
        self._following_error = False
        self._limit_active = False
        self._homing_active = False
        self._homing_attained = False
        self._homing_error = False
        self._homing_cycles = 0
        self._follow_cycles = 0
        self._quick_stop_cycles = 0
        params: Dict[Tuple[int, int], int] = {}
        for key in PARAMETERS:
            params[key] = self.profile.read_only_values.get(key, self._defaults[key])
        self.params = params     # one assignment: lock-free readers never see it half built

    def param(self, index: int, subindex: int = 0) -> int:
        """Return the raw value of a parameter, as written (the profile's units)."""
        return self.params[(index, subindex)]

    def _counts(self, index: int, subindex: int = 0) -> float:
        """Return a velocity or acceleration parameter in counts/s or counts/s^2."""
        if (index, subindex) in ACCELERATION_PARAMETERS:
            return self.params[(index, subindex)] * self.profile.counts_per_acceleration_unit
        return self.params[(index, subindex)] * self.profile.counts_per_velocity_unit

    def set_param(self, index: int, subindex: int, value: int) -> None:
        """Store a written parameter (ValueError: a homing method the profile refuses)."""
        if index == cia402.OD_HOMING_METHOD and self.profile.refuse_unsupported_homing \
                and signed(value, 8) not in self.profile.homing_methods:
            raise ValueError(f'homing method {signed(value, 8)} not supported')
        if (index, subindex) in self.params:
            self.params[(index, subindex)] = value

    def velocity_actual(self) -> int:
        """Return the velocity actual value 0x606C in the profile's unit."""
        return round(self.velocity / self.profile.counts_per_velocity_unit)

    def interpolation_period(self) -> float:
        """Return the interpolation period 0x60C2 [s]; if unset the measured SYNC period."""
        value = self.param(cia402.OD_INTERPOLATION_TIME_PERIOD, 1)
        exponent = signed(self.param(cia402.OD_INTERPOLATION_TIME_PERIOD, 2), 8)
        period = value * 10.0 ** exponent
        if period > 0:
            return period
        return self.sync_period if self.sync_period > 0 else DEFAULT_PERIOD_S

    def measure_sync(self, interval: float) -> None:
        """Take the time since the previous SYNC [s] into the measured SYNC period."""
        if not 0.0001 <= interval <= 0.1:
            return                              # the first SYNC, or a pause of the master
        self.sync_period = interval if self.sync_period <= 0 else (
            0.9 * self.sync_period + 0.1 * interval)

    # ------------------------------------------------------------------------------------
    # Mode of operation

    def set_mode(self, value: int, now: float) -> None:
        """Modes of operation 0x6060 written; ValueError for a mode the profile refuses."""
        value = signed(value, 8)
        supported = self.profile.supported_modes
        if supported is not None and value not in supported:
            raise ValueError(f'mode {value} not supported')
        delay = self.profile.mode_display_delay_s
        if delay <= 0:
            self._take_mode(value)
        else:
            self._mode_requested = (value, now + delay)

    def _take_mode(self, value: int) -> None:
        try:
            self.mode = OperationMode(value)
        except ValueError:
            self.mode = OperationMode.NO_MODE      # unknown modes: no motion
        self._follow_cycles = 0

    def supported_modes_bits(self) -> int:
        """Supported drive modes 0x6502 (bit n-1 for mode n)."""
        modes = self.profile.supported_modes or frozenset({1, 6, 8})
        return sum(1 << (mode - 1) for mode in modes if mode > 0)

    # ------------------------------------------------------------------------------------
    # State machine

    def statusword(self) -> int:
        """Statusword 0x6041."""
        state = self.state
        word = cia402.STATE_STATUSWORD.get(state, 0)
        if state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED,
                     State.QUICK_STOP_ACTIVE):
            word |= StatusBit.VOLTAGE_ENABLED
        if not self.local_control:
            word |= StatusBit.REMOTE
        if self._limit_active:
            word |= StatusBit.INTERNAL_LIMIT_ACTIVE
        if self.mode is OperationMode.HOMING:
            if self._homing_attained:
                word |= StatusBit.HOMING_ATTAINED | StatusBit.TARGET_REACHED
            if self._homing_error:
                word |= StatusBit.HOMING_ERROR
        elif self.mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
            if self.following_target():
                word |= StatusBit.CSP_DRIVE_FOLLOWS_TARGET
            if self._following_error:
                word |= StatusBit.CSP_FOLLOWING_ERROR
        return word

    def following_target(self) -> bool:
        """Whether, in mode 8, the drive uses the target (statusword bit 12)."""
        return (self.state is State.OPERATION_ENABLED
                and self._follow_cycles >= self.profile.follow_delay_cycles)

    def position_actual(self) -> int:
        """Position actual value 0x6064 [counts]: physical position plus the homing offset."""
        return round(self.physical) + self.encoder_offset

    def apply_controlword(self, controlword: int, now: float) -> None:
        """Take a controlword 0x6040 (from an RPDO or an SDO write)."""
        previous, self.controlword = self.controlword, controlword
        if self.local_control:
            return
        transition = cia402.transition_for(self.state, controlword, previous)
        if transition is not None and not (transition.number in (4, 16)
                                           and self.refuse_enable):
            low, high = self.profile.state_delay_s
            if transition.number not in DELAYED_TRANSITIONS or high <= 0:
                self._pending = None
                self._take(transition.number, transition.target)
            elif self._pending is None or self._pending[0] != transition:
                self._pending = (transition, now + self._random.uniform(low, high))
        if self.state is State.OPERATION_ENABLED and self.mode is OperationMode.HOMING:
            starting = controlword & ControlBit.HOMING_START
            if starting and not previous & ControlBit.HOMING_START:
                self._start_homing()
            elif not starting and self._homing_active:
                self._homing_active = False   # homing interrupted

    def tick(self, now: float) -> None:
        """Take a due state transition or mode change (drive's own clock)."""
        if self._pending is not None and now >= self._pending[1]:
            transition, _ = self._pending
            self._pending = None
            if self.state is transition.source:
                self._take(transition.number, transition.target)
        if self._mode_requested is not None and now >= self._mode_requested[1]:
            self._take_mode(self._mode_requested[0])
            self._mode_requested = None

    def changes_pending(self) -> bool:
        """Whether a state transition or a mode change waits for its time (lock-free read)."""
        return self._pending is not None or self._mode_requested is not None

    def random_delay(self, low: float, high: float) -> float:
        """Return a delay in [low, high] [s] from the drive's own, seeded randomness."""
        return self._random.uniform(low, high)

    def boot(self) -> None:
        """End the initialisation: transitions 0 and 1 to SWITCH ON DISABLED."""
        self.state = State.SWITCH_ON_DISABLED

    def _take(self, number: int, target: State) -> None:
        if number == 15:
            self.clear_fault()
        if target is State.OPERATION_ENABLED:
            self.target = self.position_actual()      # hold where it stands
            self._previous_target = self.target
            self._following_error_time = 0.0
            self._follow_cycles = 0
        elif target is State.QUICK_STOP_ACTIVE:
            self._quick_stop_cycles = 0
        elif self.state is State.OPERATION_ENABLED:
            self.velocity = 0.0                         # disabled: the brake holds
        self.state = target

    def enter_fault(self, code: int, register: int) -> None:
        """Transition 13: fault reaction (then FAULT once stopped), EMCY queued."""
        self.error_code = code
        self.error_register |= register | ERROR_REGISTER_GENERIC
        self.state = State.FAULT_REACTION_ACTIVE
        self._pending = None
        self._homing_active = False
        self.emcys.append((code, self.error_register))

    def clear_fault(self) -> None:
        """Fault reset (transition 15): error code and register cleared, EMCY 0 queued."""
        self.error_code = 0
        self.error_register = 0
        self._following_error = False
        self._following_error_time = 0.0
        self._homing_error = False
        self.emcys.append((0, 0))

    # ------------------------------------------------------------------------------------
    # Motion

    def step(self, dt: float) -> None:
        """Advance the model by one interpolation period ``dt`` [s]."""
        state = self.state
        if state is State.OPERATION_ENABLED:
            if self.mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION:
                if self.following_target():
                    self._follow_target(dt)
                else:                                   # target ignored: it holds
                    self._follow_cycles += 1
                    self._previous_target = self.position_actual()
                    self.velocity = 0.0
            elif self.mode is OperationMode.HOMING:
                self._step_homing(dt)
        elif state is State.QUICK_STOP_ACTIVE:
            self._quick_stop_cycles += 1
            self._step_quick_stop(dt)
        elif state is State.FAULT_REACTION_ACTIVE:
            if self._ramp_down(dt):
                self._take(14, State.FAULT)
        else:
            self.velocity = 0.0

    def _step_quick_stop(self, dt: float) -> None:
        option = signed(self.param(cia402.OD_QUICK_STOP_OPTION_CODE), 16)
        stopped = True if option == 0 else self._ramp_down(dt)
        if option == 0:
            self.velocity = 0.0
        if stopped and 0 <= option <= 4 \
                and self._quick_stop_cycles >= self.profile.quick_stop_min_cycles:
            self._take(12, State.SWITCH_ON_DISABLED)

    def _move(self, velocity: float, dt: float) -> None:
        self.velocity = velocity
        self.physical += velocity * dt
        low, high = self.stroke
        if not low <= self.physical <= high:
            self.physical = min(max(self.physical, low), high)
            self.velocity = 0.0

    def _ramp_down(self, dt: float) -> bool:
        """Decelerate on the quick stop ramp; return True once stopped."""
        step = self._counts(cia402.OD_QUICK_STOP_DECELERATION) * dt
        velocity = math.copysign(max(abs(self.velocity) - step, 0.0), self.velocity)
        self._move(velocity, dt)
        return self.velocity == 0.0

    def _follow_target(self, dt: float) -> None:
        low = signed(self.param(cia402.OD_SOFTWARE_POSITION_LIMIT, 1), 32)
        high = signed(self.param(cia402.OD_SOFTWARE_POSITION_LIMIT, 2), 32)
        target = min(max(self.target, low), high) if low < high else self.target
        self._limit_active = target != self.target
        vmax = self._counts(cia402.OD_MAX_PROFILE_VELOCITY)
        amax = self._counts(cia402.OD_MAX_ACCELERATION)
        # Feed-forward of the target's own motion plus a braking-limited correction of the
        # error left from the previous cycle (reaches a steadily moving target exactly).
        feed_forward = min(max((target - self._previous_target) / dt, -vmax), vmax)
        error = self._previous_target - (self.physical + self.encoder_offset)
        correction = math.copysign(min(abs(error) / dt, math.sqrt(2.0 * amax * abs(error))),
                                   error)
        wanted = min(max(feed_forward + correction, -vmax), vmax)
        change = min(max(wanted - self.velocity, -amax * dt), amax * dt)
        self._move(self.velocity + change, dt)
        self._previous_target = target
        self._check_following_error(target, dt)

    def _check_following_error(self, target: int, dt: float) -> None:
        window = self.param(cia402.OD_FOLLOWING_ERROR_WINDOW)
        limit_s = self.param(cia402.OD_FOLLOWING_ERROR_TIMEOUT) / 1000.0
        if abs(target - self.position_actual()) > window:
            self._following_error_time += dt
            if self._following_error_time >= limit_s and not self._following_error:
                self._following_error = True
                self.enter_fault(EMCY_FOLLOWING_ERROR, ERROR_REGISTER_PROFILE)
        else:
            self._following_error_time = 0.0

    def _homing_method(self) -> int:
        return signed(self.param(cia402.OD_HOMING_METHOD), 8)

    def _start_homing(self) -> None:
        self._homing_active = True
        self._homing_attained = False
        self._homing_error = self._homing_method() not in self.profile.homing_methods
        self._homing_cycles = 0
        if self._homing_error:
            self._homing_active = False

    def _step_homing(self, dt: float) -> None:
        if not self._homing_active:
            self.velocity = 0.0
            return
        method = self._homing_method()
        self._homing_cycles += 1
        if method in (35, 37):
            if self._homing_cycles >= HOMING_SETTLE_CYCLES:
                self._finish_homing()
            return
        speed = self._counts(cia402.OD_HOMING_SPEEDS, 1)
        direction = -1.0 if method == 17 else 1.0
        self._move(direction * speed, dt)
        reached = (self.physical <= self.home_switch if direction < 0
                   else self.physical >= self.home_switch)
        if reached:
            self.physical = float(self.home_switch)
            self._finish_homing()
        elif self.velocity == 0.0:
            self._homing_error = True          # hit an end stop without seeing the switch
            self._homing_active = False

    def _finish_homing(self) -> None:
        """End homing at the home position: the position actual value becomes the home offset."""
        self.velocity = 0.0
        home_offset = signed(self.param(cia402.OD_HOME_OFFSET), 32)
        self.encoder_offset = home_offset - round(self.physical)
        self.target = self.position_actual()
        self._previous_target = self.target
        self._homing_active = False
        self._homing_attained = True
