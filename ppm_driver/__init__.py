"""ppm_driver: ROS 2 driver for the 3-DOF 2T1R parallel sorting mechanism.

Layers, imports pointing one way (nothing below ``nodes`` imports rclpy)::

    kinematics (numpy)  <-  motion (ruckig)  <-  nodes (rclpy)
                            servo (python-can, canopen)  <-  nodes

The servo layer knows nothing about kinematics.
"""

__version__ = '0.1.0'
