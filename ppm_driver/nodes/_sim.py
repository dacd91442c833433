"""The simulated cell of servo_interface (``sim.enabled``): fake drives next to the master.

The fake CiA 402 drives start at the joints of the named pose ``sim.initial_pose``; their
homing (method 35: the current position becomes the home offset) therefore ends where they
started, a configuration of the configured modes. ``sim/inject_fault`` (ppm_interfaces/
InjectFault) makes one misbehave; ``sim/drive_positions`` (sensor_msgs/JointState) publishes
their own positions [m] read from their model, not over CAN.

The fakes share this interpreter with the driver, so the simulation relaxes the timing it
needs from the CPU (SYNC rate, following-error window, supervision periods); see the
constants below. Everything else is the servo configuration the cell uses.
"""

import dataclasses
import re
from typing import Any, Dict

from ppm_interfaces.srv import InjectFault
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ppm_driver import fake_drives, kinematics, servo
from ppm_driver.nodes._params import ParamSpec
from ppm_driver.nodes.errors import ParameterError

JOINT_NAMES = ('slider_1', 'slider_2', 'slider_3')

#: SYNC and streaming rate in simulation unless rates.sync_hz says otherwise [Hz]: half the
#: cell's 500 Hz, since the fake drives' CAN traffic shares this process's interpreter.
SIM_SYNC_HZ = 250.0
#: Following error window of the fakes unless drives.following_error_limit says otherwise [m]:
#: on a loaded machine the last position received is several cycles old when the fakes'
#: threads wait for the interpreter (the cell: 5 mm).
SIM_FOLLOWING_ERROR = 0.02
#: Supervision timing in simulation: all the fakes' threads can stall together for half a
#: second on a loaded machine; a real drive does not. Silence is still detected, within 1.5 s.
SIM_SUPERVISION = {
    'heartbeat_period': 0.5,         # s, drives' heartbeat producer time (x 3 = lost)
    'heartbeat_loss_periods': 3.0,
    'pdo_timeout': 1.5,              # s without a TPDO while SYNC runs
    'drive_consumer_timeout': 1.5,   # s, drives stop without the driver's heartbeat
}

#: The fakes' mechanical end stops lie this far beyond the widest software limit [m].
END_STOP_MARGIN_M = 0.05
#: An injected slow boot delays the boot-up by this many boot timeouts, SLOW_BOOT_MIN_S [s]
#: at least: late beyond doubt, however loaded the machine (a delay equal to the timeout
#: raced it).
SLOW_BOOT_FACTOR = 2.5
SLOW_BOOT_MIN_S = 5.0

SIM_PARAMETERS = (
    ParamSpec('sim.enabled', False,
              'Simulation: host fake CiA 402 drives on a virtual bus in this process, with the '
              'servo_sim configuration unless servo_config names another.'),
    ParamSpec('sim.initial_pose', 'home',
              'Simulation: named pose of the geometry at whose joints the fake drives start '
              '(and where their homing ends).'),
)


def simulation_config(config: 'servo.ServoConfig', values: Dict[str, Any],
                      namespace: str) -> 'servo.ServoConfig':
    """Return ``config`` on a virtual bus of its own, with the simulation's timing."""
    slug = re.sub(r'[^A-Za-z0-9_]', '_', namespace.strip('/')) or 'root'
    window = values['drives.following_error_limit'] or SIM_FOLLOWING_ERROR
    return dataclasses.replace(
        config.with_bus(values['bus.interface'] or 'virtual',
                        values['bus.channel'] or f'ppm_sim_{slug}'),
        cycle_time=config.cycle_time if values['rates.sync_hz'] else 1.0 / SIM_SYNC_HZ,
        axes=tuple(dataclasses.replace(axis, following_error_limit=window)
                   for axis in config.axes),
        **SIM_SUPERVISION)


class SimulatedDrives:
    """The fake drives of a simulated servo_interface, their services and topics."""

    def __init__(self, node: Node, values: Dict[str, Any]) -> None:
        self._node = node
        geometry = kinematics.load_geometry(values['geometry'])
        name = values['sim.initial_pose']
        if name not in geometry.named_poses:
            raise ParameterError(f"parameter 'sim.initial_pose': {name!r} is not a named pose "
                                 f"of {geometry.name!r} ({', '.join(geometry.named_poses)})")
        self.initial_joints = kinematics.solve_inverse(geometry,
                                                       geometry.named_poses[name]).as_array()
        self.drives = None
        self._config = None

    def adapt(self, config: 'servo.ServoConfig') -> 'servo.ServoConfig':
        """Return ``config`` with each axis homing where its fake drive starts."""
        return dataclasses.replace(config, axes=tuple(
            dataclasses.replace(axis, homing_offset=float(joint))
            for axis, joint in zip(config.axes, self.initial_joints)))

    def start(self, config: 'servo.ServoConfig', period: float) -> None:
        """Start the fake drives on ``config``'s bus; offer the simulation's interfaces."""
        self._config = config
        reach = max(abs(limit) for axis in config.axes
                    for limit in (axis.lower_limit, axis.upper_limit)) + END_STOP_MARGIN_M
        end_stop = max(round(reach * axis.counts_per_metre) for axis in config.axes)
        self.drives = fake_drives.FakeDriveSet(
            config.channel, [axis.node_id for axis in config.axes],
            interface=config.interface, eds=str(config.eds_path()),
            initial_positions={axis.node_id: axis.scaling.position_to_counts(float(value))
                               for axis, value in zip(config.axes, self.initial_joints)},
            stroke=(-end_stop, end_stop))
        group = MutuallyExclusiveCallbackGroup()
        self._node.create_service(InjectFault, 'sim/inject_fault', self._inject_fault,
                                  callback_group=group)
        self._publisher = self._node.create_publisher(JointState, 'sim/drive_positions', 10)
        self._node.create_timer(period, self._publish_positions, callback_group=group)

    def close(self) -> None:
        """Stop the fake drives (idempotent)."""
        drives, self.drives = self.drives, None
        if drives is not None:
            drives.close()

    def _inject_fault(self, request: InjectFault.Request,
                      response: InjectFault.Response) -> InjectFault.Response:
        try:
            kind = fake_drives.FaultKind(request.kind.strip().lower())
        except ValueError:
            known = ', '.join(k.value for k in fake_drives.FaultKind)
            response.message = f'unknown fault kind {request.kind!r}; one of {known}'
            return response
        drives = self.drives
        drive = None if drives is None else drives.drives.get(request.node_id)
        if drive is None:
            known = '' if drives is None else ', '.join(map(str, drives.drives))
            response.message = f'no fake drive with node id {request.node_id} (ids {known})'
            return response
        if request.clear:
            drive.clear_fault(kind)
        elif kind is fake_drives.FaultKind.SLOW_BOOT:
            drive.inject_fault(kind, delay=self.slow_boot_delay())
        else:
            drive.inject_fault(kind)
        response.success = True
        response.message = (f'{"cleared" if request.clear else "injected"} {kind.value} on '
                            f'node {request.node_id}')
        self._node.get_logger().warning(f'simulation: {response.message}')
        return response

    def slow_boot_delay(self) -> float:
        """Return the boot delay [s] of an injected slow boot: well beyond the boot timeout."""
        timeout = self._config.timeouts.boot if self._config is not None else 0.0
        return max(SLOW_BOOT_MIN_S, SLOW_BOOT_FACTOR * timeout)

    def _publish_positions(self) -> None:
        drives = self.drives
        if drives is None or not self._node.context.ok():
            return
        message = JointState(name=list(JOINT_NAMES))
        message.header.stamp = self._node.get_clock().now().to_msg()
        message.position = [axis.scaling.counts_to_position(drives[axis.node_id].position)
                            for axis in self._config.axes]
        self._publisher.publish(message)
