"""The process's one DriveSystem shared by the motion streamer and the node that owns it.

``servo_interface`` owns the servo.DriveSystem's life cycle (configure opens the bus, cleanup
closes it) and attaches it to the :class:`DriveHub`; the streamer and the state publisher of
the same process call the hub directly, so setpoints reach the CAN cycle with no extra latency.
The hub is the motion layer's ``SyncAlignedAxes``: an ``AxisInterface`` (``actual_positions``,
``send_setpoints``) that also names the setpoint its positions answer (``answered_setpoint``,
``describe_feedback``: matched by SYNC number); it adds ``actual_velocities`` and
:meth:`DriveHub.status`.
"""

import threading
from typing import Callable, List, Optional, Protocol, Sequence, Tuple

from ppm_driver.cell.errors import DrivesUnavailableError
from ppm_driver.cell.sent_setpoints import SentSetpoints
from ppm_driver.motion import SetpointRefusedError, SyncAlignedAxes
from ppm_driver.servo import DriveSystem, LimitError, SystemStatus

Vector3 = Tuple[float, float, float]


class SyncTagClock(Protocol):
    """The part of the streaming clock (:class:`~ppm_driver.cell.sync_clock.SyncClock`) used."""

    #: SYNC cycles the setpoints are planned ahead of the bus.
    lead_cycles: int

    def tag_for(self, system: DriveSystem) -> Optional[int]:
        """Return the SYNC the current setpoint is for, if the clock runs on ``system``."""


class DriveHub(SyncAlignedAxes):
    """The process's one DriveSystem, shared by its nodes (thread-safe attach/detach).

    servo_interface attaches the system once configured and allows motion only while its
    lifecycle state is active (torque on); :attr:`motion_allowed` says so.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._system: Optional[DriveSystem] = None
        self._motion_allowed = False
        self._fault_listeners: List[Callable[[Exception], None]] = []
        self._stop_listeners: List[Callable[[str], None]] = []
        self._clock: Optional[SyncTagClock] = None
        self._sent = SentSetpoints()
        self._answered: Optional[Vector3] = None
        self._sampled = 0             # SYNC the last positions answered (while streaming ahead)

    @property
    def system(self) -> DriveSystem:
        """Return the attached servo.DriveSystem; DrivesUnavailableError when there is none."""
        system = self._system
        if system is None:
            raise DrivesUnavailableError('drives not available: servo_interface is not '
                                         'configured (bus closed)')
        return system

    def attached_system(self) -> Optional[DriveSystem]:
        """Return the attached servo.DriveSystem or None."""
        return self._system

    def attach(self, system: DriveSystem) -> None:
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

    def set_clock(self, clock: SyncTagClock) -> None:
        """Let the streaming clock tag setpoints and align the positions handed out."""
        self._clock = clock

    def _tag(self, system: DriveSystem) -> Optional[int]:
        clock = self._clock
        return None if clock is None else clock.tag_for(system)

    @property
    def motion_allowed(self) -> bool:
        """Whether servo_interface allows motion (its lifecycle state is active)."""
        return self._motion_allowed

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

    def add_fault_listener(self, listener: Callable[[Exception], None]) -> None:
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

    def status(self) -> Optional[SystemStatus]:
        """Return the attached system's status, None while no system is attached."""
        system = self._system
        return None if system is None else system.status()
