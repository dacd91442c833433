"""Servo layer: the three slider drives as CANopen CiA 402 devices (python-can + canopen).

No ROS, no kinematics and no simulation here (the simulated drives are
:mod:`ppm_driver.fake_drives`).  Main entry points:

* :func:`load_servo_config` -> :class:`ServoConfig` (``config/servo.yaml``, ``servo_sim.yaml``)
* :class:`DriveSystem`: the master (bring-up, enable, homing, cyclic setpoints, supervision)
* :class:`SystemStatus` / :class:`AxisStatus` (with :class:`FaultCause`) / :class:`DriveProbe`
* the exceptions of :mod:`ppm_driver.servo.errors`
* :func:`use_realtime_priority` (SCHED_FIFO for a thread that serves the cycle)
"""

from ppm_driver.cia402.profile import Command, OperationMode, State
from ppm_driver.servo.config import AxisConfig, ServoConfig, ServoTimeouts, load_servo_config
from ppm_driver.rt import use_realtime_priority
from ppm_driver.servo.errors import (BusError, DriveError, DriveFaultError, DriveObjectError,
                                     DriveTimeoutError, QuickStopInterruptError, LimitError,
                                     SecondMasterError, ServoConfigError, ServoError)
from ppm_driver.servo.scaling import AxisScaling, DriveUnit
from ppm_driver.servo.status import AxisStatus, DriveProbe, FaultCause, SystemStatus
from ppm_driver.servo.system import DriveSystem

__all__ = [
    'AxisConfig', 'AxisScaling', 'AxisStatus', 'BusError', 'Command', 'DriveError',
    'DriveFaultError', 'DriveObjectError', 'DriveProbe', 'DriveSystem', 'DriveTimeoutError',
    'DriveUnit', 'FaultCause', 'QuickStopInterruptError', 'LimitError', 'OperationMode',
    'SecondMasterError',
    'ServoConfig', 'ServoConfigError', 'ServoError', 'ServoTimeouts', 'State', 'SystemStatus',
    'load_servo_config', 'use_realtime_priority',
]
