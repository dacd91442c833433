"""``bringup``: every ppm_driver node in one process, sharing one servo.DriveSystem.

::

    bringup [--sim] [--geometry NAME|PATH] [--namespace NS] [--params-file FILE]
            [--autostart] [--demo-cycle | --no-demo-cycle] [--speed-scaling S] [--ros-args ...]

Starts kinematics, servo_interface, state_publisher and trajectory_streamer in namespace ``NS``
(default ``ppm``); parameters come from ``FILE`` (default the shipped config/ppm_driver.yaml),
then from the flags, then from ``--ros-args -p``. A parameter that no node declares, a named
pose the geometry does not have, a streaming rate other than the SYNC rate or limits above the
drives' own stop it at start (``ppm_driver.cell.consistency``). The process takes
servo_interface's servo configuration's ``python_switch_interval``. servo_interface has an
executor (and threads) of its own, so its ``stop`` is served whatever the other nodes do; so
does trajectory_streamer.

``--sim`` runs fake drives in a child process (servo_interface ``sim.enabled``: a free vcan
interface or the ``ppm_ipc`` bus, see ``ppm_driver.nodes.sim``) at the cell's timing (500 Hz
SYNC, 5 mm windows, the cell's supervision, full speed), implies ``--autostart`` (configure and
enable at start) and runs the demo sorting cycle (pick, then each destination) unless
``--no-demo-cycle``. On a real cell nothing moves unless asked:
``--autostart`` only enables, ``--demo-cycle`` runs the demo. Then the nodes serve until
SIGINT or SIGTERM.
"""

import argparse
import sys
from typing import Dict, List, Optional, Sequence

from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args

from ppm_driver.cell.consistency import check_consistency
from ppm_driver.cell.hub import DriveHub
from ppm_driver.cell.process import apply_process_settings
from ppm_driver.nodes import (kinematics_node, servo_interface_node, state_publisher_node,
                              trajectory_streamer_node)
from ppm_driver.nodes.demo import SortingCycle, sorting_cycle
from ppm_driver.nodes.errors import ParameterError
from ppm_driver.nodes.params.catalog import known_parameter_names
from ppm_driver.nodes.params.spec import (check_overrides, check_parameter_file,
                                          shipped_parameter_file)
from ppm_driver.nodes.runtime.runner import ExecutorSpec, Launch, run_nodes

DEFAULT_NAMESPACE = 'ppm'
#: Executor threads: servo_interface (stop, commands, lifecycle, publishing, spare), the
#: streamer (goals in execution, feedback, joint_trajectory), the rest (services, timers, demo).
SERVO_THREADS = 5
STREAMER_THREADS = 6
OTHER_THREADS = 3
#: Named pose the demo picks parcels at.
PICK_POSE = 'pick'


def parse_arguments(argv: Sequence[str]) -> argparse.Namespace:
    """Parse bringup's own flags (ROS arguments removed)."""
    parser = argparse.ArgumentParser(prog='bringup', description=__doc__.split('\n')[0])
    parser.add_argument('--sim', action='store_true',
                        help='simulate the drives (fake CiA 402 drives in a child process, on '
                             'a free vcan or the ppm_ipc bus) at the cell\'s timing; implies '
                             '--autostart and the demo cycle')
    parser.add_argument('--geometry', help='geometry name or YAML path (overrides the '
                                           'parameter file; default sorting_cell)')
    parser.add_argument('--namespace', default=DEFAULT_NAMESPACE,
                        help='ROS namespace of every node and name (default: %(default)s)')
    parser.add_argument('--params-file', help='ROS 2 parameter file (default: the shipped '
                                              'config/ppm_driver.yaml)')
    parser.add_argument('--autostart', action='store_true',
                        help='configure and enable the drives at start')
    demo = parser.add_mutually_exclusive_group()
    demo.add_argument('--demo-cycle', dest='demo_cycle', action='store_true', default=None,
                      help='run the demo sorting cycle once the drives are enabled (default '
                           'with --sim only: on a real cell the platform moves!)')
    demo.add_argument('--no-demo-cycle', dest='demo_cycle', action='store_false',
                      help='do not run the demo sorting cycle')
    parser.add_argument('--speed-scaling', type=float,
                        help='default velocity scaling in (0, 1] of move_to goals (default: the '
                             'parameter file)')
    options = parser.parse_args(list(argv))
    if options.demo_cycle is None:
        options.demo_cycle = options.sim
    return options


def node_overrides(options: argparse.Namespace) -> Dict[str, List[Parameter]]:
    """Return the parameter overrides the flags imply, by node name."""
    geometry = [] if options.geometry is None else [Parameter('geometry', value=options.geometry)]
    servo: List[Parameter] = list(geometry)
    streamer: List[Parameter] = list(geometry)
    if options.sim:
        servo.append(Parameter('sim.enabled', value=True))   # the cell's timing, full speed
    if options.speed_scaling is not None:
        streamer.append(Parameter('speed_scaling', value=float(options.speed_scaling)))
    return {'kinematics': geometry, 'servo_interface': servo, 'state_publisher': geometry,
            'trajectory_streamer': streamer}


def build_launch(options: argparse.Namespace) -> Launch:
    """Create the nodes (after rclpy.init) and the start step (drives, demo)."""
    namespace = options.namespace
    overrides = node_overrides(options)
    hub = DriveHub()
    created: list = []
    try:
        kinematics_ = kinematics_node.KinematicsNode(
            namespace=namespace, parameter_overrides=overrides['kinematics'])
        created.append(kinematics_)
        servo = servo_interface_node.ServoInterfaceNode(
            hub, namespace=namespace, parameter_overrides=overrides['servo_interface'])
        created.append(servo)
        apply_process_settings(servo.config)   # process-wide: the entry point's to set
        state = state_publisher_node.StatePublisherNode(
            hub, namespace=namespace, parameter_overrides=overrides['state_publisher'])
        created.append(state)
        streamer = trajectory_streamer_node.TrajectoryStreamerNode(
            hub, position_limits=[(axis.lower_limit, axis.upper_limit)
                                  for axis in servo.config.axes],
            namespace=namespace, parameter_overrides=overrides['trajectory_streamer'])
        created.append(streamer)
        check_consistency(streamer.geometry, streamer.config, servo.config)
        check_overrides(created, known_parameter_names(streamer.geometry))
        demo = None
        if options.demo_cycle:
            destinations = streamer.geometry.destinations or ('chute_left', 'chute_right')
            demo = SortingCycle(streamer, sorting_cycle(PICK_POSE, destinations),
                                namespace=namespace)
            created.append(demo)
    except BaseException:
        for node in reversed(created):
            node.destroy_node()
        raise

    def start() -> None:
        enabled = servo.start() if (options.sim or options.autostart or servo.autostart) \
            else False
        log = servo.get_logger()
        drives = 'enabled' if enabled else 'not enabled'
        drives += ' (simulation)' if options.sim else ''
        log.info(f'bringup ready in namespace /{namespace.strip("/")}: geometry '
                 f'{streamer.geometry.name!r}, drives {drives}')
        if demo is not None:
            if enabled:
                demo.arm()
            else:
                log.warning('demo cycle skipped: drives not enabled')

    others = [kinematics_, state] + ([demo] if demo is not None else [])
    return Launch([ExecutorSpec([servo], SERVO_THREADS, 'ppm-servo-executor'),
                   ExecutorSpec([streamer], STREAMER_THREADS, 'ppm-streamer-executor'),
                   ExecutorSpec(others, OTHER_THREADS, 'ppm-executor')], start=start)


def main(args: Optional[List[str]] = None) -> int:
    """Bring the cell (or its simulation) up and serve until SIGINT or SIGTERM."""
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
    return run_nodes(lambda: build_launch(options), ros_args)


if __name__ == '__main__':
    raise SystemExit(main())
