"""Node ``servo_interface``: the three slider drives as a lifecycle (managed) node.

Transitions (rclpy.lifecycle): configure opens the CAN bus and configures the drives (they stop
at SWITCHED ON, no torque); activate enables them; deactivate disables them; cleanup and
shutdown release the bus. std_srvs/Trigger services ``enable``, ``disable``, ``home``, ``stop``
(CiA 402 quick stop of every drive) and ``reset_fault`` call the same servo.DriveSystem and
answer ``success: false`` with the servo layer's message when it refuses (e.g. ``enable`` while
a fault is latched).

With ``sim: true`` the node also hosts the fake drives (fake_drives.FakeDriveSet) on the same bus,
starting at the joints of the named pose ``sim.initial_pose``, and offers ``sim/inject_fault``
(ppm_interfaces/InjectFault) and ``sim/drive_positions`` (sensor_msgs/JointState, the fake
drives' own positions [m], read from their model rather than over CAN).

Run on its own, it also publishes ``servo/drive_states`` and applies ``servo/setpoints`` for
the nodes in other processes (see ppm_driver.nodes._drives); in ``bringup`` they share the
DriveSystem in-process instead.
"""

import dataclasses
from typing import List, Optional

from ppm_interfaces.msg import DriveStates
from ppm_interfaces.srv import InjectFault
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectoryPoint

from ppm_driver import fake_drives, kinematics, servo
from ppm_driver.nodes._drives import (DRIVE_STATES_TOPIC, DriveHub, SETPOINTS_TOPIC,
                                      drive_states_from_status)
from ppm_driver.nodes._params import (GEOMETRY, NODE_OPTIONS, ParamSpec, STATE_RATE,
                                      declare_parameters)
from ppm_driver.nodes._runner import run_nodes
from ppm_driver.nodes.errors import ParameterError

NODE_NAME = 'servo_interface'
JOINT_NAMES = ('slider_1', 'slider_2', 'slider_3')

#: Supervision timing in simulation. The fake drives run in this interpreter next to the
#: driver, so on a loaded machine all their threads can stall together for half a second;
#: a real drive does not. Silence is still detected, within 1.5 s instead of 0.25 s.
SIM_SUPERVISION = {
    'heartbeat_period': 0.5,         # s, drives' heartbeat producer time (x 3 = lost)
    'heartbeat_loss_periods': 3.0,
    'pdo_timeout': 1.5,              # s without a TPDO while SYNC runs
    'drive_consumer_timeout': 1.5,   # s, drives stop without the driver's heartbeat
}

PARAMETERS = (
    ParamSpec('servo_config', 'servo',
              'Servo configuration: a shipped name (config/<name>.yaml: servo, servo_sim) or a '
              'path; gives scaling, software limits, timeouts and supervision of the drives.'),
    ParamSpec('bus.interface', '',
              'python-can interface (socketcan on the cell PC, virtual in simulation); empty: '
              'as in servo_config.'),
    ParamSpec('bus.channel', '',
              'python-can channel (can0, vcan0, any name for virtual); empty: as in '
              'servo_config.'),
    ParamSpec('bus.bitrate', 0, 'CAN bitrate [bit/s]; 0: as in servo_config.',
              value_range=(0, 1_000_000)),
    ParamSpec('drives.node_ids', [1, 2, 3],
              'CANopen node IDs of the drives of sliders y1, y2, y3 (1..127, distinct).',
              value_range=(1, 127), length=3),
    ParamSpec('drives.following_error_limit', 0.0,
              'Following error window [m] of every drive (0x6065, and the master\'s own check); '
              '0: as in servo_config.', value_range=(0.0, 1.0)),
    ParamSpec('rates.sync_hz', 0.0,
              'SYNC rate [Hz] of the bus (cyclic synchronous position: one setpoint per SYNC); '
              '0: 1 / cycle_time of servo_config.', value_range=(0.0, 4000.0)),
    STATE_RATE,
    ParamSpec('autostart', False,
              'Configure and activate (enable) the drives at start instead of waiting for a '
              'lifecycle manager.'),
    ParamSpec('sim.enabled', False,
              'Simulation: host the fake CiA 402 drives (fake_drives.FakeDriveSet) on the bus.'),
    GEOMETRY,
    ParamSpec('sim.initial_pose', 'home',
              'Simulation: named pose of the geometry at whose joints the fake drives start.'),
)


def servo_config_from_parameters(values: dict) -> 'servo.ServoConfig':
    """Load servo_config and apply the bus and node ID parameters (ParameterError if bad)."""
    config = servo.load_servo_config(values['servo_config'])
    node_ids = values['drives.node_ids']
    if len(set(node_ids)) != len(node_ids):
        raise ParameterError(f"parameter 'drives.node_ids': IDs must differ, got {node_ids}")
    window = values['drives.following_error_limit'] or None
    axes = tuple(dataclasses.replace(axis, node_id=int(node_id),
                                     following_error_limit=window or axis.following_error_limit)
                 for axis, node_id in zip(config.axes, node_ids))
    sync_rate = values['rates.sync_hz']
    return dataclasses.replace(
        config.with_bus(values['bus.interface'] or None, values['bus.channel'] or None),
        axes=axes, bitrate=values['bus.bitrate'] or config.bitrate,
        cycle_time=1.0 / sync_rate if sync_rate else config.cycle_time)


class ServoInterfaceNode(LifecycleNode):
    """Lifecycle node owning the servo.DriveSystem (and, in simulation, the fake drives).

    :param hub: shared with the other nodes of the process (bringup); None: run on its own and
        offer the drives over ``servo/drive_states`` and ``servo/setpoints``.
    """

    def __init__(self, hub: Optional[DriveHub] = None, **kwargs) -> None:
        super().__init__(NODE_NAME, **NODE_OPTIONS, **kwargs)
        values = declare_parameters(self, PARAMETERS)
        self.config = servo_config_from_parameters(values)
        if values['sim.enabled']:
            self.config = dataclasses.replace(self.config, **SIM_SUPERVISION)
        self.autostart = values['autostart']
        self.hub = hub if hub is not None else DriveHub()
        self.system: Optional[servo.DriveSystem] = None
        self.fake_drives: Optional[fake_drives.FakeDriveSet] = None
        commands = MutuallyExclusiveCallbackGroup()
        publishing = MutuallyExclusiveCallbackGroup()
        for name, action in (('enable', self._enable), ('disable', self._disable),
                             ('home', self._home), ('stop', self._stop),
                             ('reset_fault', self._reset_fault)):
            self.create_service(Trigger, name, self._trigger(name, action),
                                callback_group=commands)
        period = 1.0 / values['rates.state_hz']
        if hub is None:
            self._states_publisher = self.create_publisher(DriveStates, DRIVE_STATES_TOPIC, 10)
            self.create_subscription(JointTrajectoryPoint, SETPOINTS_TOPIC, self._on_setpoint,
                                     10, callback_group=publishing)
            self.create_timer(period, self._publish_states, callback_group=publishing)
        if values['sim.enabled']:
            self._start_fake_drives(values)
            self.create_service(InjectFault, 'sim/inject_fault', self._inject_fault,
                                callback_group=commands)
            self._sim_publisher = self.create_publisher(JointState, 'sim/drive_positions', 10)
            self.create_timer(period, self._publish_sim_positions, callback_group=publishing)
        self.get_logger().info(
            f'drives {", ".join(f"{a.name}=node {a.node_id}" for a in self.config.axes)} on '
            f'{self.config.interface}:{self.config.channel}'
            + (' (simulated drives in this process)' if values['sim.enabled'] else ''))

    # ------------------------------------------------------------------ simulation
    def _start_fake_drives(self, values: dict) -> None:
        geometry = kinematics.load_geometry(values['geometry'])
        name = values['sim.initial_pose']
        if name not in geometry.named_poses:
            raise ParameterError(f"parameter 'sim.initial_pose': {name!r} is not a named pose "
                                 f"of {geometry.name!r} ({', '.join(geometry.named_poses)})")
        joints = kinematics.solve_inverse(geometry, geometry.named_poses[name]).as_array()
        self.fake_drives = fake_drives.FakeDriveSet(
            self.config.channel, [axis.node_id for axis in self.config.axes],
            interface=self.config.interface, eds=str(self.config.eds_path()),
            initial_positions={axis.node_id: axis.scaling.position_to_counts(float(value))
                               for axis, value in zip(self.config.axes, joints)})

    def _inject_fault(self, request: InjectFault.Request,
                      response: InjectFault.Response) -> InjectFault.Response:
        try:
            kind = fake_drives.FaultKind(request.kind.strip().lower())
        except ValueError:
            known = ', '.join(k.value for k in fake_drives.FaultKind)
            response.message = f'unknown fault kind {request.kind!r}; one of {known}'
            return response
        drive = self.fake_drives.drives.get(request.node_id)
        if drive is None:
            response.message = (f'no fake drive with node id {request.node_id} (ids '
                                f'{", ".join(map(str, self.fake_drives.drives))})')
            return response
        if request.clear:
            drive.clear_fault(kind)
        else:
            drive.inject_fault(kind)
        response.success = True
        response.message = f'{"cleared" if request.clear else "injected"} {kind.value} on ' \
                           f'node {request.node_id}'
        self.get_logger().warning(f'simulation: {response.message}')
        return response

    def _publish_sim_positions(self) -> None:
        if not self.context.ok():
            return
        message = JointState(name=list(JOINT_NAMES))
        message.header.stamp = self.get_clock().now().to_msg()
        message.position = [axis.scaling.counts_to_position(self.fake_drives[axis.node_id]
                                                            .position)
                            for axis in self.config.axes]
        self._sim_publisher.publish(message)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the bus and configure the drives (they end in SWITCHED ON)."""
        system = servo.DriveSystem(self.config)
        try:
            system.open()
            system.configure()
        except servo.ServoError as error:
            self.get_logger().error(f'configure failed: {error}')
            system.close()
            return TransitionCallbackReturn.FAILURE
        self.system = system
        self.hub.attach(system)
        self.get_logger().info('drives configured (switched on, no torque)')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the drives."""
        try:
            self.system.enable()
        except servo.ServoError as error:
            self.get_logger().error(f'activate failed: {error}')
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info('drives enabled')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disable the drives."""
        try:
            self.system.disable()
        except servo.ServoError as error:
            self.get_logger().error(f'disable failed: {error}')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the bus."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disable the drives if enabled, then release the bus."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the bus after a failed transition (back to unconfigured)."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        system, self.system = self.system, None
        self.hub.detach()
        if system is not None:
            try:
                system.disable()
            except servo.ServoError as error:
                self.get_logger().warning(f'disable before release failed: {error}')
            system.close()

    def start(self) -> bool:
        """Configure and activate (``autostart``); return whether the drives are enabled."""
        self.trigger_configure()
        if self.system is None:
            return False
        self.trigger_activate()
        return self._lifecycle_state() == 'active'

    def _lifecycle_state(self) -> str:
        # rclpy 7 has no public getter; its own get_state service reads the same field.
        return self._state_machine.current_state[1]

    def destroy_node(self) -> None:
        """Release the bus and stop the fake drives."""
        self._release()
        if self.fake_drives is not None:
            self.fake_drives.close()
            self.fake_drives = None
        super().destroy_node()

    # ------------------------------------------------------------------ Trigger services
    def _trigger(self, name: str, action):
        def callback(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            if self.system is None:
                response.message = (f'{name} refused: drives not configured (lifecycle state '
                                    f'{self._lifecycle_state()}; configure first)')
                return response
            try:
                response.message = action(self.system)
                response.success = True
            except servo.ServoError as error:
                response.message = f'{name} refused: {error}'
            if response.success:
                self.get_logger().info(response.message)
            else:
                self.get_logger().warning(response.message)
            return response
        return callback

    @staticmethod
    def _enable(system: 'servo.DriveSystem') -> str:
        system.enable()
        return 'drives enabled'

    @staticmethod
    def _disable(system: 'servo.DriveSystem') -> str:
        system.disable()
        return 'drives disabled'

    @staticmethod
    def _home(system: 'servo.DriveSystem') -> str:
        system.home()
        return 'drives homed (switched on; enable to move)'

    @staticmethod
    def _stop(system: 'servo.DriveSystem') -> str:
        system.quick_stop()
        return 'quick stop commanded on every drive (enable to move again)'

    @staticmethod
    def _reset_fault(system: 'servo.DriveSystem') -> str:
        system.reset_fault()
        return 'faults reset (switched on; enable to move)'

    # ------------------------------------------------------------------ topic interface
    def _publish_states(self) -> None:
        if not self.context.ok():
            return
        system = self.system
        if system is None:
            message = DriveStates()
        else:
            message = drive_states_from_status(system.status())
        message.header.stamp = self.get_clock().now().to_msg()
        self._states_publisher.publish(message)

    def _on_setpoint(self, message: JointTrajectoryPoint) -> None:
        system = self.system
        if system is None:
            return
        try:
            system.send_setpoints(list(message.positions))
        except servo.ServoError as error:
            self.get_logger().error(f'setpoint refused: {error}', throttle_duration_sec=1.0)


def main(args: Optional[List[str]] = None) -> int:
    """Run servo_interface on its own (topic interface for the other nodes)."""
    def build():
        node = ServoInterfaceNode()
        if node.autostart:
            node.start()
        return [node]
    return run_nodes(build, args, MultiThreadedExecutor)


if __name__ == '__main__':
    raise SystemExit(main())
