"""Every parameter the package's nodes declare, by node.

For refusing typos in shared parameter files (:func:`known_parameter_names`) and for generating
docs/parameters.md (tools/gen_parameter_docs.py, :func:`parameters_by_node`).
"""

from typing import Dict, List, Optional, Tuple

from ppm_driver import kinematics, motion
from ppm_driver.nodes.params import kinematics as kinematics_params
from ppm_driver.nodes.params import servo_interface as servo_interface_params
from ppm_driver.nodes.params import state_publisher as state_publisher_params
from ppm_driver.nodes.params import trajectory_streamer as trajectory_streamer_params
from ppm_driver.nodes.params.spec import ParamSpec

#: Declared by rclpy on every node itself.
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def shipped_motion_config() -> 'motion.MotionConfig':
    """Return the motion config trajectory_streamer's ``motion_config`` names by default."""
    spec = next(spec for spec in trajectory_streamer_params.BASE_PARAMETERS
                if spec.name == 'motion_config')
    return motion.load_motion_config(spec.default)


def parameters_by_node(geometry: Optional['kinematics.Geometry'] = None
                       ) -> Dict[str, Tuple[ParamSpec, ...]]:
    """Return every node's declared parameters, by node name, in declaration order.

    The motion defaults are those of the shipped motion config; ``named_poses.<name>`` are
    those of ``geometry`` (none without one).
    """
    streamer = (trajectory_streamer_params.BASE_PARAMETERS
                + trajectory_streamer_params.motion_parameters(shipped_motion_config()))
    if geometry is not None:
        streamer += trajectory_streamer_params.named_pose_parameters(geometry)
    return {
        kinematics_params.NODE_NAME: kinematics_params.PARAMETERS,
        servo_interface_params.NODE_NAME: servo_interface_params.PARAMETERS,
        state_publisher_params.NODE_NAME: state_publisher_params.PARAMETERS,
        trajectory_streamer_params.NODE_NAME: streamer,
    }


def known_parameter_names(geometry: Optional['kinematics.Geometry'] = None) -> List[str]:
    """Return every parameter name some node of ppm_driver declares, or rclpy on every node.

    ``named_poses.<name>`` are those of ``geometry`` (none without one).
    """
    names = {spec.name for specs in parameters_by_node(geometry).values() for spec in specs}
    return sorted(names | set(RCLPY_PARAMETERS))
