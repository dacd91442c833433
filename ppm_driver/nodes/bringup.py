"""``bringup``: every ppm_driver node in one process, sharing one servo.DriveSystem.

::

    bringup [--sim] [--geometry NAME|PATH] [--namespace NS] [--params-file FILE]
            [--autostart] [--no-demo-cycle] [--ros-args ...]

Starts kinematics, servo_interface, state_publisher and trajectory_streamer in namespace ``NS``
(default ``ppm``) with a MultiThreadedExecutor; parameters come from ``FILE`` (default the
shipped config/ppm_driver.yaml; a parameter no node declares is refused), then from the flags.
``--sim`` hosts the fake drives in-process on a python-can virtual bus (servo_config
``servo_sim``) and implies ``--autostart`` (configure and enable the drives at start). With the
drives enabled, one sorting cycle (pick -> chute_left -> pick -> chute_right) runs through the
``move_to`` action with its progress in the log, unless ``--no-demo-cycle``; then the nodes
keep serving until Ctrl-C.
"""

import argparse
import sys
import threading
import time
from typing import Dict, List, Optional, Sequence

from ppm_interfaces.action import MoveTo
from rclpy.action import ActionClient
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args

from ppm_driver import motion
from ppm_driver.nodes import (kinematics_node, servo_interface_node, state_publisher_node,
                              trajectory_streamer_node)
from ppm_driver.nodes._drives import DriveHub
from ppm_driver.nodes._params import (NODE_OPTIONS, check_parameter_file,
                                      shipped_parameter_file)
from ppm_driver.nodes._runner import run_nodes
from ppm_driver.nodes.errors import ParameterError

DEFAULT_NAMESPACE = 'ppm'
SORTING_CYCLE = ('pick', 'chute_left', 'pick', 'chute_right')
#: Executor threads: blocking action executions, servo commands, timers, the demo's client.
EXECUTOR_THREADS = 8
#: Python's thread switch interval in bringup [s] (default 5 ms): the SYNC, CAN and streaming
#: threads must not wait several milliseconds for the interpreter lock.
SWITCH_INTERVAL = 0.0005
#: SYNC and streaming rate with --sim [Hz]: half the cell's 500 Hz, since the fake drives' CAN
#: traffic shares this process's interpreter.
SIM_RATE = 250.0
#: Following error window of the fake drives and path tolerance with --sim [m]: the newest
#: setpoint is compared with the last position received, which on a loaded machine is several
#: cycles old when the fake drives' thread waits for the interpreter (the configs have 5 mm).
SIM_FOLLOWING_ERROR = 0.02
#: Default speed scaling with --sim: the fake drives share this process's interpreter with the
#: CAN traffic of three CiA 402 drives at the SYNC rate; on a loaded machine they fall behind
#: full-speed setpoints (following error), at half speed they keep up.
SIM_SPEED_SCALING = 0.5
#: Pause after the action server is seen, until it has matched this client too [s].
DISCOVERY_SETTLE = 0.5
#: Longest wait for one demo move [s].
DEMO_MOVE_TIMEOUT = 60.0


def known_parameter_names() -> List[str]:
    """Return every parameter name some node of bringup declares (named_poses.* aside)."""
    specs = (kinematics_node.PARAMETERS + servo_interface_node.PARAMETERS
             + state_publisher_node.PARAMETERS + trajectory_streamer_node.BASE_PARAMETERS
             + trajectory_streamer_node.motion_parameters(motion.load_motion_config('motion')))
    return sorted({spec.name for spec in specs} | {'use_sim_time'})


def parse_arguments(argv: Sequence[str]) -> argparse.Namespace:
    """Parse bringup's own flags (ROS arguments removed)."""
    parser = argparse.ArgumentParser(prog='bringup', description=__doc__.split('\n')[0])
    parser.add_argument('--sim', action='store_true',
                        help='simulate the drives in-process (fake CiA 402 drives on a '
                             'python-can virtual bus); implies --autostart')
    parser.add_argument('--geometry', help='geometry name or YAML path (overrides the '
                                           'parameter file; default sorting_cell)')
    parser.add_argument('--namespace', default=DEFAULT_NAMESPACE,
                        help='ROS namespace of every node and name (default: %(default)s)')
    parser.add_argument('--params-file', help='ROS 2 parameter file (default: the shipped '
                                              'config/ppm_driver.yaml)')
    parser.add_argument('--autostart', action='store_true',
                        help='configure and enable the drives at start')
    parser.add_argument('--no-demo-cycle', action='store_true',
                        help='do not run the sorting cycle at start')
    parser.add_argument('--speed-scaling', type=float,
                        help='default velocity scaling in (0, 1] of move_to goals (default: the '
                             f'parameter file; {SIM_SPEED_SCALING} with --sim)')
    return parser.parse_args(list(argv))


def node_overrides(options: argparse.Namespace) -> Dict[str, List[Parameter]]:
    """Return the parameter overrides the flags imply, by node name."""
    geometry = [] if options.geometry is None else [Parameter('geometry', value=options.geometry)]
    servo: List[Parameter] = list(geometry)
    if options.sim:
        servo += [Parameter('servo_config', value='servo_sim'),
                  Parameter('bus.interface', value='virtual'),
                  Parameter('bus.channel', value=f'ppm_sim_{options.namespace}'),
                  Parameter('sim.enabled', value=True),
                  Parameter('rates.sync_hz', value=SIM_RATE),
                  Parameter('drives.following_error_limit', value=SIM_FOLLOWING_ERROR)]
    streamer: List[Parameter] = list(geometry)
    if options.sim:
        streamer += [Parameter('rates.stream_hz', value=SIM_RATE),
                     Parameter('tolerances.path', value=[SIM_FOLLOWING_ERROR] * 3)]
    scaling = options.speed_scaling
    if scaling is None and options.sim:
        scaling = SIM_SPEED_SCALING
    if scaling is not None:
        streamer.append(Parameter('speed_scaling', value=float(scaling)))
    return {'kinematics': geometry, 'servo_interface': servo, 'state_publisher': geometry,
            'trajectory_streamer': streamer}


def check_consistency(streamer: 'trajectory_streamer_node.TrajectoryStreamerNode',
                      servo_node: 'servo_interface_node.ServoInterfaceNode') -> None:
    """Refuse a streaming rate other than the SYNC rate, or limits above the drives' own.

    Cyclic synchronous position mode takes one setpoint per SYNC: at a lower rate the drives
    see a staircase and fall behind. Raises ParameterError naming the parameter.
    """
    sync_rate = 1.0 / servo_node.config.cycle_time
    if abs(streamer.config.control_rate - sync_rate) > 1e-6 * sync_rate:
        raise ParameterError(
            f"parameter 'rates.stream_hz': {streamer.config.control_rate:g} Hz must equal the "
            f'drives\' SYNC rate {sync_rate:g} Hz (cycle_time in {servo_node.config.source})')
    limits = streamer.config.joint_limits
    for index, axis in enumerate(servo_node.config.axes):
        for name, planned, allowed in (
                ('limits.max_velocity', limits.max_velocity[index], axis.max_velocity),
                ('limits.max_acceleration', limits.max_acceleration[index],
                 axis.max_acceleration)):
            if planned > allowed:
                raise ParameterError(
                    f'parameter {name!r}: {planned} for {axis.name} exceeds the drive\'s '
                    f'{allowed} in {servo_node.config.source}')


class SortingCycle(Node):
    """Runs the sorting cycle once through the move_to action, logging the progress."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sorting_cycle', **NODE_OPTIONS, **kwargs)
        self._client = ActionClient(self, MoveTo, 'move_to')

    def run(self, poses: Sequence[str] = SORTING_CYCLE) -> bool:
        """Move through ``poses`` (call from a thread other than the executor's)."""
        if not self._client.wait_for_server(timeout_sec=10.0):
            self.get_logger().error('sorting cycle: move_to not available')
            return False
        time.sleep(DISCOVERY_SETTLE)
        for index, name in enumerate(poses, start=1):
            self.get_logger().info(f'sorting cycle {index}/{len(poses)}: moving to {name!r}')
            result = self._move(name)
            if result is None or result.error_code != MoveTo.Result.SUCCESSFUL:
                reason = 'no answer' if result is None else result.error_string
                self.get_logger().error(f'sorting cycle stopped at {name!r}: {reason}')
                return False
            self.get_logger().info(f'sorting cycle {index}/{len(poses)}: at {name!r} after '
                                   f'{result.duration:.3f} s')
        self.get_logger().info('sorting cycle done; serving')
        return True

    def _move(self, name: str) -> Optional[MoveTo.Result]:
        done = threading.Event()
        answer: List = []

        def on_result(future) -> None:
            answer.append(future.result().result)
            done.set()

        def on_goal(future) -> None:
            handle = future.result()
            if not handle.accepted:
                done.set()
                return
            handle.get_result_async().add_done_callback(on_result)

        self._client.send_goal_async(MoveTo.Goal(named_pose=name)).add_done_callback(on_goal)
        if not done.wait(DEMO_MOVE_TIMEOUT) or not answer:
            return None
        return answer[0]

    def destroy_node(self) -> None:
        """Destroy the action client, then the node."""
        self._client.destroy()
        super().destroy_node()


def build_nodes(options: argparse.Namespace) -> List[Node]:
    """Create the nodes (after rclpy.init), start the drives and the demo as asked."""
    namespace = options.namespace
    overrides = node_overrides(options)
    hub = DriveHub()
    kinematics = kinematics_node.KinematicsNode(
        namespace=namespace, parameter_overrides=overrides['kinematics'])
    servo = servo_interface_node.ServoInterfaceNode(
        hub, namespace=namespace, parameter_overrides=overrides['servo_interface'])
    state = state_publisher_node.StatePublisherNode(
        hub, namespace=namespace, parameter_overrides=overrides['state_publisher'])
    streamer = trajectory_streamer_node.TrajectoryStreamerNode(
        hub, namespace=namespace, parameter_overrides=overrides['trajectory_streamer'])
    nodes: List[Node] = [kinematics, servo, state, streamer]
    check_consistency(streamer, servo)
    enabled = False
    if options.sim or options.autostart or servo.autostart:
        enabled = servo.start()
    log = servo.get_logger()
    log.info(f'bringup ready in namespace /{namespace.strip("/")}: geometry '
             f'{streamer.geometry.name!r}, drives '
             f'{"enabled" if enabled else "not enabled"}{" (simulation)" if options.sim else ""}')
    if not options.no_demo_cycle:
        if enabled:
            demo = SortingCycle(namespace=namespace)
            nodes.append(demo)
            threading.Thread(target=demo.run, name='ppm-sorting-cycle', daemon=True).start()
        else:
            log.warning('sorting cycle skipped: drives not enabled (use --sim or --autostart, '
                        'or configure and activate servo_interface)')
    return nodes


def main(args: Optional[List[str]] = None) -> int:
    """Bring the cell (or its simulation) up and serve until Ctrl-C."""
    argv = list(sys.argv if args is None else args)
    try:
        options = parse_arguments(remove_ros_args(argv)[1:])
    except SystemExit as exit_request:
        return int(exit_request.code or 0)
    params_file = options.params_file or shipped_parameter_file()
    ros_args = argv[:1]
    if params_file is not None:   # first, so that -p on the command line wins over the file
        try:
            check_parameter_file(params_file, known_parameter_names(), ('named_poses.',))
        except ParameterError as error:
            print(f'error: {error}', file=sys.stderr)
            return 1
        ros_args += ['--ros-args', '--params-file', str(params_file), '--']
    ros_args += argv[1:]
    sys.setswitchinterval(SWITCH_INTERVAL)
    return run_nodes(lambda: build_nodes(options), ros_args,
                     lambda: MultiThreadedExecutor(num_threads=EXECUTOR_THREADS))


if __name__ == '__main__':
    raise SystemExit(main())
