"""ppm_driver: ROS 2 driver for the 3-DOF 2T1R parallel sorting mechanism.

Layers, imports pointing one way (nothing below ``nodes`` imports rclpy)::

    nodes (rclpy)  ->  cell  ->  motion (ruckig)  ->  kinematics (numpy)
                             ->  servo (python-can, canopen)  ->  cia402, canbus
    fake_drives    ->  cia402, canbus  (never the master)

``rt``, ``child_process`` and ``config_paths`` serve every layer. The servo layer knows
nothing about kinematics or motion; docs/architecture.md has the whole picture.
"""

__version__ = '0.1.0'
