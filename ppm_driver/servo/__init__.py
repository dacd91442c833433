"""Servo layer: the three slider drives as CANopen CiA 402 devices (python-can + canopen).

No ROS and no kinematics here.  Main entry points:

* :func:`load_servo_config` -> :class:`ServoConfig` (``config/servo.yaml``, ``servo_sim.yaml``)
* :class:`DriveSystem`: the master (bring-up, enable, homing, cyclic setpoints, supervision)
* :class:`FakeDriveSet` / :class:`FakeDrive` / :class:`FaultKind`: the simulated drives
* the exceptions of :mod:`ppm_driver.servo.errors`
"""

from ppm_driver.servo.cia402 import Command, OperationMode, State
from ppm_driver.servo.config import AxisConfig, ServoConfig, ServoTimeouts, load_servo_config
from ppm_driver.servo.errors import (BusError, DriveError, DriveFaultError, DriveTimeoutError,
                                     LimitError, ServoConfigError, ServoError)
from ppm_driver.servo.fake_drive import FakeDrive, FakeDriveSet, FaultKind
from ppm_driver.servo.scaling import AxisScaling
from ppm_driver.servo.system import AxisStatus, DriveProbe, DriveSystem, SystemStatus

__all__ = [
    'AxisConfig', 'AxisScaling', 'AxisStatus', 'BusError', 'Command', 'DriveError',
    'DriveFaultError', 'DriveProbe', 'DriveSystem', 'DriveTimeoutError', 'FakeDrive',
    'FakeDriveSet', 'FaultKind', 'LimitError', 'OperationMode', 'ServoConfig',
    'ServoConfigError', 'ServoError', 'ServoTimeouts', 'State', 'SystemStatus',
    'load_servo_config',
]
