"""Every parameter the package's nodes declare, for refusing typos in shared parameter files."""

from typing import List, Optional

from ppm_driver import kinematics, motion


def known_parameter_names(geometry: Optional['kinematics.Geometry'] = None) -> List[str]:
    """Return every parameter name some node of ppm_driver declares.

    ``named_poses.<name>`` are those of ``geometry`` (none without one). rclpy declares
    ``use_sim_time`` and ``start_type_description_service`` on every node itself.
    """
    from ppm_driver.nodes import (kinematics_node, servo_interface_node, state_publisher_node,
                                  trajectory_streamer_node)
    specs = (kinematics_node.PARAMETERS + servo_interface_node.PARAMETERS
             + state_publisher_node.PARAMETERS + trajectory_streamer_node.BASE_PARAMETERS
             + trajectory_streamer_node.motion_parameters(motion.load_motion_config('motion')))
    names = {spec.name for spec in specs} | {'use_sim_time', 'start_type_description_service'}
    if geometry is not None:
        names |= {spec.name for spec in trajectory_streamer_node.named_pose_parameters(geometry)}
    return sorted(names)
