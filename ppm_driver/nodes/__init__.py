"""ROS 2 nodes of ppm_driver: thin rclpy adapters over the kinematics, motion and servo layers.

One console script per node (``ros2 run ppm_driver <name>``): ``kinematics``,
``state_publisher``, ``trajectory_streamer``, ``servo_interface`` and ``bringup`` (all of them in
one process, optionally with simulated drives). No math and no CAN logic lives here.
"""
