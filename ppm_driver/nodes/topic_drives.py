"""How the nodes reach the drives: in-process (cell.DriveHub) or over topics (TopicDrives).

Both satisfy the motion layer's ``AxisInterface`` (``actual_positions``, ``send_setpoints``) and
add ``actual_velocities``; :func:`drive_states_of` gives a ppm_interfaces/DriveStates snapshot of
either, so ``trajectory_streamer`` and ``state_publisher`` do not care which one they have.

* :class:`~ppm_driver.cell.DriveHub` (``bringup``, one process): ``servo_interface`` owns the
  servo.DriveSystem and attaches it to the hub; the other nodes call it directly.
* :class:`TopicDrives` (each node its own process, ``ros2 run``): ``servo_interface`` publishes
  ``servo/drive_states`` (DriveStates, at ``rates.state_hz``) and applies the
  trajectory_msgs/JointTrajectoryPoint setpoints it receives on ``servo/setpoints``. Every
  setpoint crosses DDS, so the streaming rate and jitter depend on the machine; good for
  simulation and commissioning, while a production cell runs ``bringup``.
"""

import math
import time
from typing import Callable, List, Optional, Sequence, Tuple, Union

from ppm_interfaces.msg import DriveState, DriveStates
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectoryPoint

from ppm_driver import cia402, servo
from ppm_driver.cell.hub import DriveHub
from ppm_driver.nodes.errors import DrivesUnavailableError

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


def drive_states_from_status(status: 'servo.SystemStatus', stamp=None) -> DriveStates:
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


def drive_states_of(drives: Union[DriveHub, TopicDrives]) -> Optional[DriveStates]:
    """Return a snapshot of ``drives``: None while the hub has no system or topics are stale.

    From the hub, ``enabled`` also needs servo_interface to allow motion (lifecycle active).
    """
    if isinstance(drives, TopicDrives):
        return drives.drive_states()
    status = drives.status()
    if status is None:
        return None
    message = drive_states_from_status(status)
    message.enabled = message.enabled and drives.motion_allowed
    return message
