"""Node ``state_publisher``: the mechanism's state from the drives' actual positions.

At ``rates.state_hz`` it reads one snapshot of the drives and publishes ``joint_states``
(sensor_msgs/JointState: slider_1..3 positions [m] and velocities [m/s]), and, where the direct
kinematics of the configured assembly mode has a real solution, ``platform_pose``
(geometry_msgs/PoseStamped: E at (a, y, z), rotation beta about y) and ``platform_state``
(ppm_interfaces/PlatformState: pose, joints, modes, margins, drives). Without a real pose the
platform_state carries NaN for the pose and zeros for the modes. ``markers``
(visualization_msgs/MarkerArray: rails, links, joints) follow at ``rates.markers_hz``, and
``/diagnostics`` (diagnostic_msgs/DiagnosticArray: one status per drive, ERROR when faulted,
and one for the mechanism, level from the singularity classifier) at ``rates.diagnostics_hz``.
"""

import math
from typing import List, Optional, Tuple

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped
from ppm_interfaces.msg import DriveStates, PlatformState
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ppm_driver import kinematics
from ppm_driver.kinematics import LINKS, linkage_points, rail_segments
from ppm_driver.cell.hub import DriveHub
from ppm_driver.nodes import convert
from ppm_driver.nodes.params.catalog import known_parameter_names
from ppm_driver.nodes.params.spec import check_overrides, declare_parameters, NODE_OPTIONS
from ppm_driver.nodes.params.state_publisher import NODE_NAME, PARAMETERS
from ppm_driver.nodes.runtime.runner import checked, run_nodes
from ppm_driver.nodes.topic_drives import drive_states_of, TopicDrives

JOINT_NAMES = ('slider_1', 'slider_2', 'slider_3')

LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
          'reject': DiagnosticStatus.ERROR}
LINK_COLOR = ColorRGBA(r=0.2, g=0.5, b=0.9, a=1.0)
RAIL_COLOR = ColorRGBA(r=0.5, g=0.5, b=0.5, a=1.0)
JOINT_COLOR = ColorRGBA(r=0.9, g=0.6, b=0.1, a=1.0)
MARKER_LIFETIME = Duration(sec=1)


class StatePublisherNode(Node):
    """Publishes joint states, platform pose and state, markers and diagnostics.

    :param drives: cell.DriveHub shared in-process (bringup); None: TopicDrives over
        ``servo/drive_states`` from a servo_interface in another process.
    """

    def __init__(self, drives: Optional[DriveHub] = None, **kwargs) -> None:
        super().__init__(NODE_NAME, **NODE_OPTIONS, **kwargs)
        values = declare_parameters(self, PARAMETERS)
        self.geometry = kinematics.load_geometry(values['geometry'])
        self.frame_id = values['frame_id']
        self.drives = drives if drives is not None else TopicDrives(
            self, values['rates.state_hz'])
        self._prefix = self.get_fully_qualified_name()
        self._joint_publisher = self.create_publisher(JointState, 'joint_states', 10)
        self._pose_publisher = self.create_publisher(PoseStamped, 'platform_pose', 10)
        self._state_publisher = self.create_publisher(PlatformState, 'platform_state', 10)
        self._marker_publisher = self.create_publisher(MarkerArray, 'markers', 10)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._latest: Optional[PlatformState] = None
        self._latest_error = 'no drive snapshot yet'
        self.create_timer(1.0 / values['rates.state_hz'], self.publish_state)
        self.create_timer(1.0 / values['rates.markers_hz'], self.publish_markers)
        self.create_timer(1.0 / values['rates.diagnostics_hz'], self.publish_diagnostics)

    # ------------------------------------------------------------------ state
    def publish_state(self) -> None:
        """Read the drives once and publish joint_states, platform_pose, platform_state."""
        snapshot = drive_states_of(self.drives)
        if snapshot is None or len(snapshot.drives) != 3 or any(
                math.isnan(d.position) for d in snapshot.drives):
            self._latest, self._latest_error = None, 'drives not available (bus closed or no ' \
                                                      'feedback yet)'
            return
        stamp = self.get_clock().now().to_msg()
        positions = [float(d.position) for d in snapshot.drives]
        velocities = [0.0 if math.isnan(d.velocity) else float(d.velocity)
                      for d in snapshot.drives]
        joint_state = JointState(name=list(JOINT_NAMES), position=positions,
                                 velocity=velocities)
        joint_state.header.stamp = stamp
        self._joint_publisher.publish(joint_state)
        state = self._platform_state(positions, velocities, snapshot)
        state.header.stamp = stamp
        state.header.frame_id = self.frame_id
        self._state_publisher.publish(state)
        self._latest = state
        if not math.isnan(state.y):
            pose = PoseStamped()
            pose.header = state.header
            pose.pose.position.x = float(self.geometry.a)
            pose.pose.position.y = state.y
            pose.pose.position.z = state.z
            pose.pose.orientation = convert.quaternion_about_y(state.beta)
            self._pose_publisher.publish(pose)

    def _platform_state(self, positions: List[float], velocities: List[float],
                        snapshot: DriveStates) -> PlatformState:
        state = PlatformState(joints=positions, joint_velocities=velocities,
                              drives=list(snapshot.drives))
        state.y = state.z = state.beta = convert.NAN
        try:
            joints = kinematics.Joints(*positions)
            pose = kinematics.solve_forward(self.geometry, joints)
            state.y, state.z, state.beta = float(pose.y), float(pose.z), float(pose.beta)
            margins = kinematics.singularity_margins(self.geometry, joints, pose)
            report = kinematics.classify(margins, self.geometry.thresholds)
            state.margins = convert.margins_msg(margins, report)
            assembly, working = kinematics.identify_modes(self.geometry, joints, pose)
            state.assembly_mode = convert.assembly_mode_msg(assembly)
            state.working_mode = convert.working_mode_msg(working)
            self._latest_error = ''
        except kinematics.KinematicsError as error:
            self._latest_error = f'no platform pose for joints {positions} m: {error}'
        return state

    # ------------------------------------------------------------------ markers
    def publish_markers(self) -> None:
        """Draw the rails, the links and the joints of the latest configuration."""
        state = self._latest
        if state is None or math.isnan(state.y):
            return
        joints = kinematics.Joints(*state.joints)
        pose = kinematics.Pose(state.y, state.z, state.beta)
        try:
            points = linkage_points(self.geometry, joints, pose)
        except kinematics.KinematicsError:
            return
        stamp = self.get_clock().now().to_msg()
        rails = self._marker(0, 'rails', Marker.LINE_LIST, RAIL_COLOR, 0.01, stamp)
        for start, end in rail_segments(self.geometry):
            rails.points += [_point(start), _point(end)]
        links = self._marker(1, 'links', Marker.LINE_LIST, LINK_COLOR, 0.015, stamp)
        for first, second in LINKS:
            links.points += [_point(points[first]), _point(points[second])]
        spheres = self._marker(2, 'joints', Marker.SPHERE_LIST, JOINT_COLOR, 0.03, stamp)
        spheres.points = [_point(p) for p in points.values()]
        self._marker_publisher.publish(MarkerArray(markers=[rails, links, spheres]))

    def _marker(self, marker_id: int, namespace: str, kind: int, color: ColorRGBA,
                width: float, stamp) -> Marker:
        marker = Marker(id=marker_id, ns=namespace, type=kind, action=Marker.ADD, color=color,
                        lifetime=MARKER_LIFETIME)
        marker.header.frame_id = self.frame_id
        marker.header.stamp = stamp
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = marker.scale.z = width
        return marker

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self) -> None:
        """Publish one status per drive and one for the mechanism."""
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        snapshot = drive_states_of(self.drives)
        if snapshot is not None:
            for drive in snapshot.drives:
                array.status.append(self._drive_status(drive, snapshot))
        array.status.append(self._mechanism_status())
        self._diagnostics_publisher.publish(array)

    def _drive_status(self, drive, snapshot: DriveStates) -> DiagnosticStatus:
        status = DiagnosticStatus(name=f'{self._prefix}: drive {drive.name}',
                                  hardware_id=f'CANopen node {drive.node_id}')
        status.level, status.message = drive_diagnosis(drive, snapshot)
        status.values = [KeyValue(key='state', value=drive.state),
                         KeyValue(key='fault_cause', value=drive.fault_cause),
                         KeyValue(key='position [m]', value=f'{drive.position:.6f}'),
                         KeyValue(key='velocity [m/s]', value=f'{drive.velocity:.6f}'),
                         KeyValue(key='heartbeat_ok', value=str(drive.heartbeat_ok))]
        return status

    def _mechanism_status(self) -> DiagnosticStatus:
        status = DiagnosticStatus(name=f'{self._prefix}: mechanism',
                                  hardware_id=f'geometry {self.geometry.name}')
        state = self._latest
        if state is None or self._latest_error:
            status.level = DiagnosticStatus.ERROR if state is not None else DiagnosticStatus.STALE
            status.message = self._latest_error
            return status
        margins = state.margins
        status.level = LEVELS.get(margins.level, DiagnosticStatus.ERROR)
        status.message = f'singularity level {margins.level}, nearest {margins.nearest}'
        status.values = [KeyValue(key=f'{name} [{"rad" if name == "parallel_theta" else "m"}]',
                                  value=f'{getattr(margins, name):.6f}')
                         for name in convert.MARGIN_FIELDS]
        return status


def drive_diagnosis(drive, snapshot: DriveStates) -> Tuple[int, str]:
    """Return the /diagnostics level and message of one drive.

    ERROR: a latched fault of this drive or of the whole bus (bus-off, lost bus, a second
    master), no heartbeat, the bus unusable. WARN: a healthy drive stopped by another drive's
    fault, or an emergency that is no fault. OK otherwise.
    """
    cause = drive.fault_cause
    if drive.fault or (cause and cause != 'stopped'):
        return DiagnosticStatus.ERROR, (f'{cause or "fault"}: '
                                        f'{drive.fault_message or drive.state}')
    if not drive.heartbeat_ok or not snapshot.bus_ok:
        return DiagnosticStatus.ERROR, 'no heartbeat' if snapshot.bus_ok else 'bus not usable'
    if cause == 'stopped' or snapshot.faults:
        return DiagnosticStatus.WARN, f'stopped by another fault ({drive.state})'
    if drive.warning:
        return DiagnosticStatus.WARN, f'warning: {drive.warning}'
    return DiagnosticStatus.OK, drive.state


def _point(values) -> Point:
    return Point(x=float(values[0]), y=float(values[1]), z=float(values[2]))


def main(args: Optional[List[str]] = None) -> int:
    """Run state_publisher on its own (drives from servo/drive_states)."""
    return run_nodes(lambda: [checked(StatePublisherNode(), lambda node: check_overrides(
        [node], known_parameter_names(), ('named_poses.',)))], args, usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
