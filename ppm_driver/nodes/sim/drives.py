"""The simulated cell of servo_interface (``sim.enabled``): fake drives in a process of their own.

The fake CiA 402 drives (``ppm-fake-drive``, :class:`~ppm_driver.fake_drives.FakeDriveProcess`)
run in a child process, joined to the driver by a CAN bus that crosses processes
(:mod:`ppm_driver.nodes.sim.bus`: a free vcan interface, else ppm_ipc). The driver's SYNC cycle
runs in a process of its own too (:mod:`ppm_driver.servo.cycle.in_process`), so the simulation
runs the cell's servo configuration unchanged: ``servo_sim.yaml`` differs from ``servo.yaml``
only in the bus and in what the fakes model. Nothing listens on a network port; the children end
with this process.

The fakes start at the joints of the named pose ``sim.initial_pose``; their homing (method 35:
the current position becomes the home offset) therefore ends where they started, a
configuration of the configured modes.  ``sim/inject_fault`` (ppm_interfaces/InjectFault)
makes one misbehave; ``sim/drive_positions`` (sensor_msgs/JointState) publishes the positions
[m] the fakes report on their control channel, not over CAN.
"""

import dataclasses
from typing import Any, Dict, Optional

from ppm_interfaces.srv import InjectFault
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ppm_driver import fake_drives, kinematics, servo
from ppm_driver.nodes.errors import ParameterError, StartupError
from ppm_driver.nodes.sim.bus import release_vcan

JOINT_NAMES = ('slider_1', 'slider_2', 'slider_3')

#: The fakes' mechanical end stops lie this far beyond the widest software limit [m].
END_STOP_MARGIN_M = 0.05
#: SCHED_FIFO priority of the fake drives' process, under the SYNC cycle's (servo_sim: 50):
#: they stand for drives, which answer every SYNC in time whatever the PC does (where the
#: priority is not permitted they run at the normal scheduler; ppm-fake-drive warns).
FAKE_DRIVE_PRIORITY = 40
#: An injected slow boot delays the boot-up by this many boot timeouts, SLOW_BOOT_MIN_S [s]
#: at least: late beyond doubt, however loaded the machine.
SLOW_BOOT_FACTOR = 2.5
SLOW_BOOT_MIN_S = 5.0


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
        self.drives: Optional[fake_drives.FakeDriveProcess] = None
        self._config: Optional['servo.ServoConfig'] = None

    def adapt(self, config: 'servo.ServoConfig') -> 'servo.ServoConfig':
        """Return ``config`` with each axis homing where its fake drive starts."""
        return dataclasses.replace(config, axes=tuple(
            dataclasses.replace(axis, homing_offset=float(joint))
            for axis, joint in zip(config.axes, self.initial_joints)))

    def start(self, config: 'servo.ServoConfig', period: float) -> None:
        """Start the fake drives on ``config``'s bus; offer the simulation's interfaces.

        Raises StartupError when the fake drive process does not come up.
        """
        self._config = config
        reach = max(abs(limit) for axis in config.axes
                    for limit in (axis.lower_limit, axis.upper_limit)) + END_STOP_MARGIN_M
        end_stop = max(round(reach * axis.counts_per_metre) for axis in config.axes)
        try:
            self.drives = fake_drives.FakeDriveProcess(
                config.interface, config.channel, [axis.node_id for axis in config.axes],
                initial_positions={axis.node_id: axis.scaling.position_to_counts(float(value))
                                   for axis, value in zip(config.axes, self.initial_joints)},
                stroke=(-end_stop, end_stop), priority=FAKE_DRIVE_PRIORITY)
        except fake_drives.FakeDriveError as error:
            release_vcan(config.channel)
            raise StartupError(f'simulation: {error}') from error
        group = MutuallyExclusiveCallbackGroup()
        self._node.create_service(InjectFault, 'sim/inject_fault', self._inject_fault,
                                  callback_group=group)
        self._publisher = self._node.create_publisher(JointState, 'sim/drive_positions', 10)
        self._node.create_timer(period, self._publish_positions, callback_group=group)

    @property
    def description(self) -> str:
        """Say where the fake drives run (for the node's ready message)."""
        drives = self.drives
        return 'no simulated drives' if drives is None else (
            f'simulated drives in process {drives.pid} on {drives.interface}:'
            f'{drives.channel}')

    def close(self) -> None:
        """Stop the fake drives and give the bus back (idempotent)."""
        drives, self.drives = self.drives, None
        if drives is not None:
            drives.close()
        if self._config is not None:
            release_vcan(self._config.channel)

    def _inject_fault(self, request: InjectFault.Request,
                      response: InjectFault.Response) -> InjectFault.Response:
        try:
            kind = fake_drives.FaultKind(request.kind.strip().lower())
        except ValueError:
            known = ', '.join(k.value for k in fake_drives.FaultKind)
            response.message = f'unknown fault kind {request.kind!r}; one of {known}'
            return response
        drives, config = self.drives, self._config
        node_ids = [] if config is None else [axis.node_id for axis in config.axes]
        if drives is None or request.node_id not in node_ids:
            known = ', '.join(map(str, node_ids))
            response.message = f'no fake drive with node id {request.node_id} (ids {known})'
            return response
        if request.clear:
            reply = drives.clear(request.node_id, kind)
        elif kind is fake_drives.FaultKind.SLOW_BOOT:
            reply = drives.inject(request.node_id, kind, delay=self.slow_boot_delay())
        else:
            reply = drives.inject(request.node_id, kind)
        if not reply.get('ok'):
            response.message = f'fake drives refused: {reply.get("error")}'
            return response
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
        drives, config = self.drives, self._config
        if drives is None or config is None or not self._node.context.ok():
            return
        try:
            counts = drives.positions()
        except fake_drives.FakeDriveError as error:
            self._node.get_logger().error(f'simulation: no positions from the fake drives: '
                                          f'{error}', throttle_duration_sec=1.0)
            return
        message = JointState(name=list(JOINT_NAMES))
        message.header.stamp = self._node.get_clock().now().to_msg()
        message.position = [axis.scaling.counts_to_position(counts[axis.node_id])
                            for axis in config.axes]
        self._publisher.publish(message)
