"""Build script of the ppm_driver ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'ppm_driver'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'tools']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.eds')),
        ('share/' + PACKAGE + '/config/geometry', glob('config/geometry/*.yaml')),
        ('share/' + PACKAGE + '/config/drives', glob('config/drives/*.yaml')),
    ],
    # PyPI names of package.xml's non-ROS dependencies (and tools/requirements.txt's); the ROS
    # ones (rclpy, ament_index_python, the messages) come from the ROS install.
    install_requires=['setuptools', 'numpy', 'pyyaml', 'ruckig', 'python-can', 'canopen',
                      'matplotlib'],
    zip_safe=True,
    maintainer='ppm_driver developers',
    maintainer_email='dev@ppm-robotics.invalid',
    description='ROS 2 driver for the 3-DOF 2T1R parallel sorting mechanism.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            # Command-line tools (no ROS needed).
            'ppm-kinematics = ppm_driver.kinematics.cli:main',
            'ppm-plan = ppm_driver.motion.cli:main',
            'ppm-servo = ppm_driver.servo.cli:main',
            'ppm-fake-drive = ppm_driver.fake_drives.cli:main',
            # ROS 2 nodes: `ros2 run ppm_driver <name>`.
            'kinematics = ppm_driver.nodes.kinematics_node:main',
            'state_publisher = ppm_driver.nodes.state_publisher_node:main',
            'trajectory_streamer = ppm_driver.nodes.trajectory_streamer_node:main',
            'servo_interface = ppm_driver.nodes.servo_interface_node:main',
            'bringup = ppm_driver.nodes.bringup:main',
        ],
        # python-can interfaces: can.Bus(interface='ppm_ipc', channel=NAME) joins the
        # processes of this machine on one bus (simulation, benchmarks; see servo/ipc_bus.py).
        'can.interface': [
            'ppm_ipc=ppm_driver.canbus.ipc.bus:IpcBus',
        ],
    },
)
