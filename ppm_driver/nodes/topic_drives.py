"""How the nodes reach the drives: in-process (:class:`DriveHub`) or over topics.

Both satisfy the motion layer's ``AxisInterface`` (``actual_positions``, ``send_setpoints``) and
add ``actual_velocities`` and ``drive_states`` (a ppm_interfaces/DriveStates snapshot), so
``trajectory_streamer`` and ``state_publisher`` do not care which one they have.

* :class:`DriveHub` (``bringup``, one process): ``servo_interface`` owns the servo.DriveSystem's
  life cycle (configure opens the bus, cleanup closes it) and attaches it to the hub; the other
  nodes call it directly. Setpoints reach the CAN cycle with no extra latency.
* :class:`TopicDrives` (each node its own process, ``ros2 run``): ``servo_interface`` publishes
  ``servo/drive_states`` (DriveStates, at ``rates.state_hz``) and applies the
  trajectory_msgs/JointTrajectoryPoint setpoints it receives on ``servo/setpoints``. Every
  setpoint crosses DDS, so the streaming rate and jitter depend on the machine; good for
  simulation and commissioning, while a production cell runs ``bringup``.
"""

import bisect
import math
import threading
import time
from typing import Callable, List, Optional, Sequence, Tuple

from ppm_interfaces.msg import DriveState, DriveStates
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectoryPoint

from ppm_driver import cia402
from ppm_driver.nodes.errors import DrivesUnavailableError
from ppm_driver.motion import SetpointRefusedError
from ppm_driver.servo import BusError, LimitError, use_realtime_priority

#: Topic of the drives' snapshot published by servo_interface (relative to the namespace).
DRIVE_STATES_TOPIC = 'servo/drive_states'
#: Topic of the position setpoints servo_interface applies (relative to the namespace).
SETPOINTS_TOPIC = 'servo/setpoints'
#: A DriveStates snapshot older than this many publishing periods, and at least
#: STALE_MIN_S, counts as lost (DDS delivery on a loaded machine can pause that long).
STALE_PERIODS = 5.0
STALE_MIN_S = 1.0

Vector3 = Tuple[float, float, float]
FAULT_STATES = tuple(state.value for state in cia402.FAULT_STATES)


def drive_states_from_status(status, stamp=None) -> DriveStates:
    """Convert a servo.SystemStatus to a DriveStates message (NaN for unknown positions)."""
    message = DriveStates(bus_ok=bool(status.bus_ok), faults=list(status.faults))
    if stamp is not None:
        message.header.stamp = stamp
    enabled = bool(status.axes)
    for axis in status.axes:
        faulted = axis.fault is not None or axis.state in FAULT_STATES
        message.drives.append(DriveState(
            name=axis.name, node_id=int(axis.node_id), state=axis.state, fault=faulted,
            fault_cause='' if axis.fault_cause is None else str(axis.fault_cause.value),
            warning=axis.warning or '',
            fault_message=axis.fault or (axis.last_emcy if faulted and axis.last_emcy else ''),
            heartbeat_ok=bool(axis.heartbeat_ok),
            position=math.nan if axis.position is None else float(axis.position),
            velocity=math.nan if axis.velocity is None else float(axis.velocity)))
        enabled = enabled and axis.enabled and axis.state == 'OPERATION ENABLED'
    message.enabled = enabled and not status.faulted
    return message


class _SentSetpoints:
    """The setpoints [m] queued for the latest SYNCs, by SYNC number (thread-safe)."""

    #: SYNCs remembered (a few times SyncClock.LEAD_CYCLES).
    KEPT = 512
    #: A setpoint older than this many SYNCs is not taken as still in force: streaming has
    #: paused since (between goals the drives may have been homed, disabled, re-enabled).
    MAX_HOLD_SYNCS = 128

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._syncs: List[int] = []
        self._setpoints: List[Vector3] = []

    def add(self, sync: int, positions: Sequence[float]) -> None:
        """Remember the setpoint queued for ``sync`` (SYNC numbers only grow; else reset)."""
        setpoint = (float(positions[0]), float(positions[1]), float(positions[2]))
        with self._lock:
            if self._syncs and sync <= self._syncs[-1]:
                self._syncs, self._setpoints = [], []
            self._syncs.append(sync)
            self._setpoints.append(setpoint)
            if len(self._syncs) > 2 * self.KEPT:
                del self._syncs[:self.KEPT], self._setpoints[:self.KEPT]

    def for_sync(self, sync: int) -> Optional[Vector3]:
        """Return the setpoint in force at ``sync``: the last queued for it or before."""
        with self._lock:
            index = bisect.bisect_right(self._syncs, sync) - 1
            if index < 0 or sync - self._syncs[index] > self.MAX_HOLD_SYNCS:
                return None
            return self._setpoints[index]

    def clear(self) -> None:
        """Forget every setpoint (the drives' targets were reset: attach, enable, disable)."""
        with self._lock:
            self._syncs, self._setpoints = [], []


class DriveHub:
    """The process's one DriveSystem, shared by its nodes (thread-safe attach/detach).

    servo_interface attaches the system once configured and allows motion only while its
    lifecycle state is active (torque on); :meth:`drive_states` reports ``enabled`` only then.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._system = None
        self._motion_allowed = False
        self._fault_listeners: List[Callable] = []
        self._stop_listeners: List[Callable[[str], None]] = []
        self._clock: Optional['SyncClock'] = None
        self._sent = _SentSetpoints()
        self._answered: Optional[Vector3] = None
        self._sampled = 0             # SYNC the last positions answered (while streaming ahead)

    @property
    def system(self):
        """Return the attached servo.DriveSystem; DrivesUnavailableError when there is none."""
        system = self._system
        if system is None:
            raise DrivesUnavailableError('drives not available: servo_interface is not '
                                         'configured (bus closed)')
        return system

    def attached_system(self):
        """Return the attached servo.DriveSystem or None."""
        return self._system

    def attach(self, system) -> None:
        """Share ``system`` (configured by servo_interface) and register the fault listeners."""
        with self._lock:
            self._system = system
            self._sent.clear()
            for listener in self._fault_listeners:
                system.add_fault_listener(listener)

    def detach(self) -> None:
        """Stop sharing the system (before servo_interface closes the bus)."""
        with self._lock:
            self._system = None
            self._motion_allowed = False

    def set_clock(self, clock: 'SyncClock') -> None:
        """Let the streaming clock tag setpoints and align the positions handed out."""
        self._clock = clock

    def _tag(self, system) -> Optional[int]:
        clock = self._clock
        return None if clock is None else clock.tag_for(system)

    def set_motion_allowed(self, allowed: bool) -> None:
        """Allow motion (servo_interface active) or not (any other lifecycle state)."""
        self._motion_allowed = bool(allowed)
        self._sent.clear()

    def add_stop_listener(self, listener: Callable[[str], None]) -> None:
        """Call ``listener(reason)`` when servo_interface commands a quick stop."""
        with self._lock:
            self._stop_listeners.append(listener)

    def notify_quick_stop(self, reason: str) -> None:
        """Tell the stop listeners that the drives were quick-stopped (they stop streaming)."""
        with self._lock:
            listeners = list(self._stop_listeners)
        for listener in listeners:
            listener(reason)

    def add_fault_listener(self, listener: Callable) -> None:
        """Call ``listener(ServoError)`` on every drive fault, also of later attached systems."""
        with self._lock:
            self._fault_listeners.append(listener)
            if self._system is not None:
                self._system.add_fault_listener(listener)

    def actual_positions(self) -> Vector3:
        """Return the slider positions [m] the drives reported for the streamer's feedback.

        While the SyncClock streams ahead: those answering the SYNC ``lead_cycles + 1`` before
        the current setpoint's (the latest when the streamer is on time, older ones while it
        catches up), or the last SYNC every drive has answered if that is older (their TPDOs
        are late: positions are never extrapolated), so that :meth:`answered_setpoint` is the
        setpoint applied one SYNC before them.
        """
        system = self.system
        tag = self._tag(system)
        if tag is None:
            self._answered = None
            return system.actual_positions()
        sampled = tag - self._clock.lead_cycles - 1
        # Not beyond the SYNC every drive has answered: positions that have not come yet
        # (the drives' TPDOs queued in a late process) are not guessed.
        answered = system.answered_syncs()
        if None not in answered:
            sampled = min(sampled, *answered)
        # Sampled at SYNC ``sampled``: the answer to the setpoint applied one SYNC before (or
        # the last one before it, which the drives held, when the clock skipped SYNCs).
        self._answered = self._sent.for_sync(sampled - 1)
        self._sampled = sampled
        return system.actual_positions(sync=sampled)

    def describe_feedback(self) -> str:
        """Say which SYNCs the last positions and their setpoint belong to (for error texts)."""
        system = self._system
        if self._answered is None or system is None:
            return ''
        answered = '/'.join('-' if n is None else str(n) for n in system.answered_syncs())
        return (f'positions of SYNC {self._sampled} against the setpoint applied at SYNC '
                f'{self._sampled - 1}; drives last answered SYNC {answered}, '
                f'{system.first_open_sync - 2} sent')

    def answered_setpoint(self) -> Optional[Vector3]:
        """Return the setpoint [m] the positions last returned answer (None: not known).

        The streamer's path tolerance compares with it: matched by SYNC, it stays right when
        the streaming clock skips SYNCs (counting sends would not).
        """
        return self._answered

    def send_setpoints(self, positions: Sequence[float]) -> None:
        """Send three position setpoints [m] (queued for the SYNC of the streaming clock).

        Raises DrivesUnavailableError while servo_interface is not active (no torque),
        motion.SetpointRefusedError when the drives' limits refuse one (the streamer then stops
        jerk-limited) and the servo layer's other errors unchanged.
        """
        system = self.system
        if not self._motion_allowed:
            faults = system.status().faults
            raise DrivesUnavailableError(f'drive fault: {faults[0]}' if faults else
                                         'drives not enabled: servo_interface is not active')
        tag = self._tag(system)
        try:
            system.send_setpoints(positions, sync=tag)
        except LimitError as error:
            raise SetpointRefusedError(str(error)) from error
        if tag is not None:
            self._sent.add(tag, positions)

    def actual_velocities(self) -> Vector3:
        """Return the actual slider velocities [m/s]."""
        return self.system.actual_velocities()

    def drive_states(self) -> Optional[DriveStates]:
        """Return a snapshot of the drives, None while no system is attached."""
        system = self._system
        if system is None:
            return None
        message = drive_states_from_status(system.status())
        message.enabled = message.enabled and self._motion_allowed
        return message


class TopicDrives:
    """The drives of a servo_interface in another process, reached over two topics.

    :param node: the node that subscribes and publishes (its namespace applies).
    :param state_rate: rate [Hz] at which servo_interface publishes DriveStates; a snapshot
        older than STALE_PERIODS periods makes every call raise DrivesUnavailableError.
    """

    def __init__(self, node: Node, state_rate: float) -> None:
        self._latest: Optional[DriveStates] = None
        self._received = 0.0
        self._stale_after = max(STALE_PERIODS / state_rate, STALE_MIN_S)
        self._listeners: List[Callable] = []
        self._publisher = node.create_publisher(JointTrajectoryPoint, SETPOINTS_TOPIC, 10)
        node.create_subscription(DriveStates, DRIVE_STATES_TOPIC, self._on_states, 10)

    def _on_states(self, message: DriveStates) -> None:
        had_faults = bool(self._latest is not None and self._latest.faults)
        self._latest = message
        self._received = time.monotonic()
        if message.faults and not had_faults:
            for listener in self._listeners:
                listener(DrivesUnavailableError(f'drive fault: {message.faults[0]}'))

    def add_fault_listener(self, listener: Callable) -> None:
        """Call ``listener(error)`` when the published snapshot first reports a fault."""
        self._listeners.append(listener)

    def _fresh(self) -> DriveStates:
        latest = self._latest
        if latest is None or time.monotonic() - self._received > self._stale_after:
            raise DrivesUnavailableError(
                f'no fresh {DRIVE_STATES_TOPIC} from servo_interface (is it running and '
                f'configured?)')
        if len(latest.drives) != 3:
            raise DrivesUnavailableError(f'{DRIVE_STATES_TOPIC} has {len(latest.drives)} '
                                         f'drives, expected 3')
        return latest

    def actual_positions(self) -> Vector3:
        """Return the slider positions [m] of the latest snapshot."""
        first, second, third = (d.position for d in self._fresh().drives)
        return first, second, third

    def actual_velocities(self) -> Vector3:
        """Return the slider velocities [m/s] of the latest snapshot."""
        first, second, third = (d.velocity for d in self._fresh().drives)
        return first, second, third

    def send_setpoints(self, positions: Sequence[float]) -> None:
        """Publish three setpoints [m]; DrivesUnavailableError when faulted or not enabled."""
        latest = self._fresh()
        if latest.faults:
            raise DrivesUnavailableError(f'drive fault: {latest.faults[0]}')
        if not latest.enabled:
            raise DrivesUnavailableError('drives not enabled')
        self._publisher.publish(JointTrajectoryPoint(positions=[float(p) for p in positions]))

    def drive_states(self) -> Optional[DriveStates]:
        """Return the latest snapshot (None before the first or when stale)."""
        try:
            return self._fresh()
        except DrivesUnavailableError:
            return None


class SyncClock:
    """The streamer's clock: time counted in SYNC cycles of the hub's DriveSystem, ahead.

    The drives apply a setpoint per SYNC, so the streamer computes each setpoint for the SYNC
    that will apply it (its *tag*) and the hub queues it for that SYNC
    (``DriveSystem.send_setpoints(..., sync=tag)``).  It plans :attr:`lead_cycles` SYNCs
    ahead of the bus: the cycle (a process of its own) sends the queued setpoints on time
    while this process is late by up to that many cycles (a busy executor, the planner, the
    machine), and after such a delay the streamer catches up at once (the clock does not wait
    while it is behind).  Later than that, it skips to the next SYNC it can still reach; the
    drives hold the last setpoint for the SYNCs between (:meth:`take_missed` counts them, and
    the StreamerRunner aborts a goal in motion rather than resume it at speed).  The
    hub hands the streamer the positions the drives reported for the setpoint
    ``lead_cycles + 2`` tags back: the streamer's path tolerance compares with that one
    (:func:`feedback_delay_cycles`).  While no system is attached or SYNC is not running
    it falls back to the monotonic clock (setpoints go with the next SYNC); the time never goes
    backwards.
    """

    #: Longest wait for one SYNC cycle before falling back to the monotonic clock [s].
    SYNC_TIMEOUT = 0.1
    #: SYNC cycles the setpoints are planned ahead of the bus (100 ms at 500 Hz).
    LEAD_CYCLES = 50

    def __init__(self, hub: DriveHub) -> None:
        self._hub = hub
        self.lead_cycles = self.LEAD_CYCLES
        self._now = time.monotonic()
        self._system = None
        self._tag: Optional[int] = None
        self.skipped_cycles = 0       # SYNCs no setpoint was made for (later than the lead)
        self._missed = 0              # of those, not yet taken by take_missed()
        self._realtime_thread: Optional[int] = None
        hub.set_clock(self)

    def now(self) -> float:
        """Return the current time [s] (advanced by :meth:`sleep_until`)."""
        return self._now

    def take_missed(self) -> int:
        """Return the SYNCs skipped since the last call (the drives held a setpoint)."""
        missed, self._missed = self._missed, 0
        return missed

    def tag_for(self, system) -> Optional[int]:
        """Return the SYNC the current setpoint is for, if the clock runs on ``system``."""
        return self._tag if system is self._system else None

    def sleep_until(self, deadline: float) -> None:
        """Wait until ``deadline`` [s]: whole SYNC cycles when synchronised, else sleep."""
        system = self._hub.attached_system()
        if system is not None and system.sync_running:
            try:
                self._advance(system, deadline)
                return
            except BusError:   # no SYNC within SYNC_TIMEOUT: fall back for this period
                self._system, self._tag = None, None
        self._system, self._tag = None, None
        remaining = deadline - self._now
        if remaining > 0.0:
            time.sleep(remaining)
            self._now = deadline

    def _advance(self, system, deadline: float) -> None:
        period = system.sync_period
        count = system.wait_for_cycle(self.SYNC_TIMEOUT, 0)
        earliest = system.first_open_sync         # the first SYNC whose frames are not taken
        count = max(count, earliest - 2)
        if system is not self._system or self._tag is None:
            if self._realtime_thread != threading.get_ident():
                # The streamer's thread keeps the drives' queue filled: it runs at the
                # priority of the master's receive thread, whose SYNCs it waits for.
                self._realtime_thread = threading.get_ident()
                use_realtime_priority(system.config.master_thread_priority, 'ppm-streamer')
            self._system, self._tag = system, earliest
            self._now = max(self._now, deadline)
            return
        cycles = max(0, math.ceil((deadline - self._now) / period - 1e-9))
        tag = self._tag + cycles
        if tag < earliest:                        # later than the lead: skip ahead
            self.skipped_cycles += earliest - tag
            self._missed += earliest - tag
            cycles += earliest - tag
            tag = earliest
        ahead = tag - (count + 1 + self.lead_cycles)
        if ahead > 0:
            count = system.wait_for_cycle(self.SYNC_TIMEOUT + ahead * period, ahead)
        self._tag = tag
        self._now += cycles * period


#: SYNC cycles from a setpoint's SYNC to the TPDO that reports it: applied at its SYNC,
#: sampled at the next one (CiA 402 drives answer with the position before the new target).
FEEDBACK_PIPELINE_CYCLES = 2


def feedback_delay_cycles(drives, tolerances) -> int:
    """Return the streamer's ``feedback_delay_cycles`` for ``drives``.

    With the in-process hub (bringup) the SyncClock streams ahead and the hub aligns the
    positions: ``LEAD_CYCLES + FEEDBACK_PIPELINE_CYCLES``; otherwise the motion
    configuration's own value (``tolerances``: a motion.Tolerances).
    """
    if isinstance(drives, DriveHub):
        return SyncClock.LEAD_CYCLES + FEEDBACK_PIPELINE_CYCLES
    return tolerances.feedback_delay_cycles
