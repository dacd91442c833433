"""How the nodes of one process reach the drives: one shared servo.DriveSystem.

``servo_interface`` owns the DriveSystem's life cycle (configure opens the bus, cleanup closes
it) and attaches it to a :class:`DriveHub`; ``trajectory_streamer`` and ``state_publisher`` in the
same process (``bringup``) read and command the drives through that hub. The hub satisfies the
motion layer's ``AxisInterface`` (``actual_positions``, ``send_setpoints``), so the streamer uses
it as its axes. Without an attached system every call raises DrivesUnavailableError.
"""

import threading
from typing import Callable, List, Optional, Sequence, Tuple

from ppm_driver.nodes.errors import DrivesUnavailableError


class DriveHub:
    """The process's one DriveSystem, shared by its nodes (thread-safe attach/detach)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._system = None
        self._fault_listeners: List[Callable] = []

    @property
    def system(self):
        """The attached servo.DriveSystem; DrivesUnavailableError when there is none."""
        system = self._system
        if system is None:
            raise DrivesUnavailableError('drives not available: servo_interface is not '
                                         'configured (bus closed)')
        return system

    @property
    def attached(self) -> bool:
        """Return True when a DriveSystem is shared (bus open, drives configured)."""
        return self._system is not None

    def attach(self, system) -> None:
        """Share ``system`` (configured by servo_interface) and register the fault listeners."""
        with self._lock:
            self._system = system
            for listener in self._fault_listeners:
                system.add_fault_listener(listener)

    def detach(self) -> None:
        """Stop sharing the system (before servo_interface closes the bus)."""
        with self._lock:
            self._system = None

    def add_fault_listener(self, listener: Callable) -> None:
        """Call ``listener(DriveError)`` on every drive fault, also of later attached systems."""
        with self._lock:
            self._fault_listeners.append(listener)
            if self._system is not None:
                self._system.add_fault_listener(listener)

    # AxisInterface of the motion layer ----------------------------------------------------

    def actual_positions(self) -> Tuple[float, float, float]:
        """Actual slider positions [m]."""
        return self.system.actual_positions()

    def send_setpoints(self, positions: Sequence[float]) -> None:
        """Send three position setpoints [m]; raises the servo layer's errors unchanged."""
        self.system.send_setpoints(positions)

    # Read-outs for state publishing ---------------------------------------------------------

    def actual_velocities(self) -> Tuple[float, float, float]:
        """Actual slider velocities [m/s]."""
        return self.system.actual_velocities()

    def status(self) -> Optional[object]:
        """servo.SystemStatus of the attached system, None when there is none."""
        system = self._system
        return None if system is None else system.status()
