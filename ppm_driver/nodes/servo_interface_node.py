"""Node ``servo_interface``: the three slider drives as a lifecycle (managed) node.

The lifecycle state and the drives never contradict each other (as in ros2_canopen's
lifecycle device driver):

=============  =========================================================================
unconfigured   bus closed, no DriveSystem
inactive       bus open, drives configured, **no torque** (SWITCHED ON; after a quick stop or
               a fault SWITCH ON DISABLED or FAULT); homing and reset_fault happen here
active         torque: every drive OPERATION ENABLED, setpoints accepted; motion only here
finalized      bus closed
=============  =========================================================================

Transitions: configure opens the bus and configures the drives; activate enables them (refused
while a fault is latched); deactivate disables them; cleanup and shutdown release the bus. An
unavailable transition is answered ``success: false`` (see ``runtime.lifecycle``). The
std_srvs/Trigger services keep to the table: ``enable`` is the activate transition and
``disable`` the deactivate one; ``stop`` commands a CiA 402 quick stop of every drive at once
(its own callback group, so homing, enabling or anything else running never delays it), aborts
the running motion and then deactivates; a drive fault deactivates the same way. ``home`` runs
in inactive, ``reset_fault`` clears latched faults (and leaves healthy drives alone when nothing
is latched).

With ``sim.enabled`` the node also hosts the fake drives on a bus that crosses processes (a free
vcan interface or ppm_ipc, see ``ppm_driver.nodes.sim``), with the simulation's servo
configuration, and offers ``sim/inject_fault`` and ``sim/drive_positions``.

Its main (and bringup's) applies the process-wide settings of the node's servo configuration
(``python_switch_interval``, see ``cell.apply_process_settings``) once the node is created.

Run on its own, it publishes ``servo/drive_states`` and applies ``servo/setpoints`` for the nodes
in other processes (see ppm_driver.nodes.topic_drives); in ``bringup`` they share the DriveSystem
in-process instead.
"""

import dataclasses
import threading
from typing import Callable, List, Optional

from ppm_interfaces.msg import DriveStates
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectoryPoint

from ppm_driver import servo
from ppm_driver.cell.hub import DriveHub
from ppm_driver.cell.process import apply_process_settings
from ppm_driver.nodes.errors import ParameterError
from ppm_driver.nodes.params.catalog import known_parameter_names
from ppm_driver.nodes.params.servo_interface import NODE_NAME, PARAMETERS
from ppm_driver.nodes.params.spec import check_overrides, declare_parameters, NODE_OPTIONS
from ppm_driver.nodes.runtime.lifecycle import GuardedLifecycleNode
from ppm_driver.nodes.runtime.runner import checked, ExecutorSpec, Launch, run_nodes
from ppm_driver.nodes.sim.bus import simulation_config
from ppm_driver.nodes.sim.drives import SimulatedDrives
from ppm_driver.nodes.topic_drives import (DRIVE_STATES_TOPIC, drive_states_from_status,
                                           SETPOINTS_TOPIC)


def servo_config_from_parameters(values: dict, namespace: str) -> 'servo.ServoConfig':
    """Load servo_config and apply the bus, node ID and rate parameters (ParameterError)."""
    sim = values['sim.enabled']
    config = servo.load_servo_config(values['servo_config'] or ('servo_sim' if sim else 'servo'))
    node_ids = values['drives.node_ids']
    if len(set(node_ids)) != len(node_ids):
        raise ParameterError(f"parameter 'drives.node_ids': IDs must differ, got {node_ids}")
    window = values['drives.following_error_limit']
    axes = tuple(dataclasses.replace(axis, node_id=int(node_id),
                                     following_error_limit=window or axis.following_error_limit)
                 for axis, node_id in zip(config.axes, node_ids))
    sync_rate = values['rates.sync_hz']
    config = dataclasses.replace(
        config.with_bus(values['bus.interface'] or None, values['bus.channel'] or None),
        axes=axes, bitrate=values['bus.bitrate'] or config.bitrate,
        cycle_time=1.0 / sync_rate if sync_rate else config.cycle_time)
    if sim:
        config = simulation_config(config, values, namespace)
    return config


class ServoInterfaceNode(GuardedLifecycleNode):
    """Lifecycle node owning the servo.DriveSystem (and, in simulation, the fake drives).

    :param hub: cell.DriveHub shared with the other nodes of the process (bringup); None: run
        on its own and offer the drives over ``servo/drive_states`` and ``servo/setpoints``.
    """

    #: Python loggers of the libraries this node runs, and their child logger names.
    LIBRARY_LOGGERS = {'ppm_driver.servo': 'servo', 'ppm_driver.fake_drives': 'sim'}

    def __init__(self, hub: Optional[DriveHub] = None, **kwargs) -> None:
        super().__init__(NODE_NAME, **NODE_OPTIONS, **kwargs)
        values = declare_parameters(self, PARAMETERS)
        self.sim: Optional[SimulatedDrives] = None
        if values['sim.enabled']:
            self.sim = SimulatedDrives(self, values)
        self.config = servo_config_from_parameters(values, self.get_namespace())
        if self.sim is not None:
            self.config = self.sim.adapt(self.config)
        self.autostart = values['autostart']
        self.hub = hub if hub is not None else DriveHub()
        self.system: Optional[servo.DriveSystem] = None
        # A quick stop has a group of its own: nothing else (homing, enabling, a transition,
        # publishing) can hold it up. The commands may block for seconds; they share one.
        stop_group = MutuallyExclusiveCallbackGroup()
        commands = MutuallyExclusiveCallbackGroup()
        self.create_service(Trigger, 'stop', self._on_stop, callback_group=stop_group)
        for name, action in (('enable', self._enable), ('disable', self._disable),
                             ('home', self._home), ('reset_fault', self._reset_fault)):
            self.create_service(Trigger, name, self._trigger(name, action),
                                callback_group=commands)
        self.hub.add_fault_listener(self._on_fault)
        period = 1.0 / values['rates.state_hz']
        if hub is None:
            publishing = MutuallyExclusiveCallbackGroup()
            self._states_publisher = self.create_publisher(DriveStates, DRIVE_STATES_TOPIC, 10)
            self.create_subscription(JointTrajectoryPoint, SETPOINTS_TOPIC, self._on_setpoint,
                                     10, callback_group=publishing)
            self.create_timer(period, self._publish_states, callback_group=publishing)
        if self.sim is not None:
            self.sim.start(self.config, period)
        self.ready_message = (
            f'drives {", ".join(f"{a.name}=node {a.node_id}" for a in self.config.axes)} on '
            f'{self.config.interface}:{self.config.channel} ({self.config.source})'
            + (f' with {self.sim.description}' if self.sim else ''))

    def service_name(self, name: str) -> str:
        """Return the fully qualified name of one of this node's services."""
        return self.resolve_service_name(name)

    def lifecycle_hint(self, label: str) -> str:
        """Return the command line that runs lifecycle transition ``label`` on this node."""
        return f'ros2 lifecycle set {self.get_fully_qualified_name()} {label}'

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the bus and configure the drives (they end in SWITCHED ON, no torque)."""
        system = servo.DriveSystem(self.config)
        try:
            system.open()
            system.configure()
        except servo.DriveTimeoutError as error:
            if not _only_not_booted(system):
                return self._configure_failed(system, error)
            self.get_logger().warning(
                f'configured without every drive: {error}; enable waits until it is configured')
        except servo.ServoError as error:
            return self._configure_failed(system, error)
        self.system = system
        self.hub.attach(system)
        self.get_logger().info('drives configured (switched on, no torque)')
        return TransitionCallbackReturn.SUCCESS

    def _configure_failed(self, system: 'servo.DriveSystem',
                          error: Exception) -> TransitionCallbackReturn:
        self.transition_error = str(error)
        self.get_logger().error(f'configure failed: {error}')
        system.close()
        return TransitionCallbackReturn.FAILURE

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the drives (torque on); refused while a fault is latched."""
        try:
            self.system.enable()
        except servo.ServoError as error:
            self.transition_error = self._with_services(str(error))
            self.get_logger().error(f'activate failed: {self.transition_error}')
            return TransitionCallbackReturn.FAILURE
        self.hub.set_motion_allowed(True)
        self.get_logger().info('drives enabled')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disable the drives (torque off)."""
        self.hub.set_motion_allowed(False)
        self._disable_quietly()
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

    def _disable_quietly(self) -> None:
        system = self.system
        if system is None:
            return
        try:
            system.disable()
        except servo.ServoError as error:
            # After a quick stop or a fault the drives have no torque already.
            self.get_logger().info(f'disable: {error}')

    def _release(self) -> None:
        self.hub.set_motion_allowed(False)
        system, self.system = self.system, None
        self.hub.detach()
        if system is not None:
            try:
                system.disable()
            except servo.ServoError as error:
                self.get_logger().warning(f'disable before release failed: {error}')
            system.close()
            self.get_logger().info('drives disabled, bus released')

    def start(self) -> bool:
        """Configure and activate (``autostart``); return whether the drives are enabled."""
        for label in ('configure', 'activate'):
            success, message = self.request_transition(label)
            if not success:
                self.get_logger().error(f'autostart: {message}')
                return False
        return True

    def prepare_shutdown(self) -> None:
        """Disable the drives and release the bus (before the executors stop)."""
        with self._transition_lock:
            self._release()
        if self.sim is not None:
            self.sim.close()

    def destroy_node(self) -> None:
        """Release the bus and stop the fake drives, then destroy the node."""
        self.prepare_shutdown()
        super().destroy_node()

    # ------------------------------------------------------------------ stop and faults
    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        system = self.system
        if system is None:
            response.message = 'stop: drives not configured (no torque, nothing to stop)'
            response.success = True
            return response
        system.quick_stop()
        self.hub.notify_quick_stop('quick stop requested on ' + self.service_name('stop'))
        response.success = True
        response.message = (f'quick stop commanded on every drive; they decelerate on their '
                            f'quick-stop ramp and lose torque; call {self.service_name("enable")}'
                            ' to move again')
        self.get_logger().warning(response.message)
        self._deactivate_in_background('quick stop')
        return response

    def _on_fault(self, error: Exception) -> None:
        self.get_logger().error(f'drive fault: {self._with_services(str(error))}')
        self._deactivate_in_background('drive fault')

    def _deactivate_in_background(self, reason: str) -> None:
        """Bring the lifecycle to inactive (the drives have lost torque) without waiting."""
        def deactivate() -> None:
            with self._transition_lock:
                if self.lifecycle_state == 'active':
                    success, message = self.request_transition('deactivate')
                    self.get_logger().info(f'{reason}: lifecycle {message}')
        threading.Thread(target=deactivate, name='ppm-servo-deactivate', daemon=True).start()

    def _with_services(self, message: str) -> str:
        """Name the ROS services where the servo layer speaks of resetting and enabling."""
        return (f'{message} (reset with {self.service_name("reset_fault")}, then '
                f'{self.service_name("enable")})' if 'reset' in message else message)

    # ------------------------------------------------------------------ Trigger services
    def _trigger(self, name: str, action: Callable[[], str]):
        def callback(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            if self.system is None:
                response.message = (f'{name} refused: drives not configured (lifecycle state '
                                    f'{self.lifecycle_state}; first: '
                                    f'{self.lifecycle_hint("configure")})')
                self.get_logger().warning(response.message)
                return response
            try:
                response.success, response.message = True, action()
            except servo.ServoError as error:
                response.message = f'{name} refused: {self._with_services(str(error))}'
            except _Refused as refusal:
                response.message = f'{name} refused: {refusal}'
            if response.success:
                self.get_logger().info(response.message)
            else:
                self.get_logger().warning(response.message)
            return response
        return callback

    def _enable(self) -> str:
        if self.lifecycle_state == 'active':
            return 'drives already enabled (lifecycle active)'
        self.get_logger().info('enabling the drives')
        success, message = self.request_transition('activate')
        if not success:
            raise _Refused(message)
        return f'drives enabled (lifecycle {message})'

    def _disable(self) -> str:
        if self.lifecycle_state != 'active':
            with self._transition_lock:
                self._disable_quietly()
            return f'drives disabled (lifecycle {self.lifecycle_state})'
        success, message = self.request_transition('deactivate')
        if not success:
            raise _Refused(message)
        return f'drives disabled (lifecycle {message})'

    def _home(self) -> str:
        with self._transition_lock:
            if self.lifecycle_state != 'inactive':
                raise _Refused(f'homing needs lifecycle state inactive (no torque), not '
                               f'{self.lifecycle_state!r}: call {self.service_name("disable")} '
                               'first')
            self.get_logger().info('homing started')
            self.system.home()
        return f'drives homed (no torque; call {self.service_name("enable")} to move)'

    def _reset_fault(self) -> str:
        with self._transition_lock:
            if not self.system.status().faulted:
                return 'no fault latched: nothing to reset (drives left as they are)'
            self.system.reset_fault()
        return f'faults reset (no torque; call {self.service_name("enable")} to move)'

    # ------------------------------------------------------------------ topic interface
    def _publish_states(self) -> None:
        if not self.context.ok():
            return
        system = self.system
        message = DriveStates() if system is None else drive_states_from_status(system.status())
        message.enabled = message.enabled and self.lifecycle_state == 'active'
        message.header.stamp = self.get_clock().now().to_msg()
        self._states_publisher.publish(message)

    def _on_setpoint(self, message: JointTrajectoryPoint) -> None:
        system = self.system
        if system is None or self.lifecycle_state != 'active':
            self.get_logger().error('setpoint refused: lifecycle not active',
                                    throttle_duration_sec=1.0)
            return
        try:
            system.send_setpoints(list(message.positions))
        except servo.ServoError as error:
            self.get_logger().error(f'setpoint refused: {error}', throttle_duration_sec=1.0)


class _Refused(Exception):
    """A Trigger service refused by this node (not by the servo layer)."""


#: Bring-up phases of a drive that is late but on its way (the servo layer picks it up).
LATE_PHASES = ('absent', 'booting', 'configuring', 'starting')


def _only_not_booted(system: 'servo.DriveSystem') -> bool:
    """Whether every drive is configured or late and still on its way (booting, configuring)."""
    axes = system.status().axes
    return any(axis.phase in LATE_PHASES for axis in axes) and all(
        axis.phase in ('ready',) + LATE_PHASES for axis in axes)


def main(args: Optional[List[str]] = None) -> int:
    """Run servo_interface on its own (topic interface for the other nodes)."""
    def build() -> Launch:
        node = checked(ServoInterfaceNode(), lambda node: check_overrides(
            [node], known_parameter_names(), ('named_poses.',)))
        apply_process_settings(node.config)   # process-wide: the entry point's to set
        return Launch([ExecutorSpec([node], threads=4)],
                      start=node.start if node.autostart else None)
    return run_nodes(build, args, usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
