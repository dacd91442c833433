"""CiA 402 drive profile without a bus: states, commands, transitions, modes, EMCY, PDO packing.

Pure tables and functions (no python-can, no canopen): the master (:mod:`ppm_driver.servo`)
and the simulated drives (:mod:`ppm_driver.fake_drives`) share them.

* :mod:`ppm_driver.cia402.profile`: object indices, :class:`State`, :class:`Command`,
  :class:`OperationMode`, the transition table with the standard's numbers;
* :mod:`ppm_driver.cia402.emcy`: emergency error codes (CiA 301/402) and their descriptions;
* :mod:`ppm_driver.cia402.pdo`: packing a mapped PDO into one struct.
"""

from ppm_driver.cia402.emcy import (  # noqa: F401
    describe_emcy, EMCY_CAN_BUS_OFF_RECOVERED, EMCY_CAN_ERROR_PASSIVE, EMCY_CAN_OVERRUN,
    EMCY_CONTINUOUS_OVER_CURRENT, EMCY_DC_LINK_OVER_VOLTAGE, EMCY_DC_LINK_UNDER_VOLTAGE,
    EMCY_DRIVE_TEMPERATURE, EMCY_FOLLOWING_ERROR, EMCY_GENERIC, EMCY_HEARTBEAT_ERROR,
    EMCY_MOTOR_BLOCKED, EMCY_NO_ERROR, EMCY_POSITION_SENSOR, EMCY_REFERENCE_LIMIT, format_emcy,)
from ppm_driver.cia402.profile import (  # noqa: F401
    Command, commands_in, ControlBit, DEVICE_PROFILE_402, FAULT_STATES,
    FAULT_TRANSITION_NUMBER,
    next_transition, OD_CONSUMER_HEARTBEAT_TIME, OD_CONTROLWORD, OD_DEVICE_TYPE, OD_ERROR_CODE,
    OD_ERROR_REGISTER, OD_FOLLOWING_ERROR_ACTUAL_VALUE, OD_FOLLOWING_ERROR_TIMEOUT,
    OD_FOLLOWING_ERROR_WINDOW, OD_HOME_OFFSET, OD_HOMING_ACCELERATION, OD_HOMING_METHOD,
    OD_HOMING_SPEEDS, OD_INTERPOLATION_TIME_PERIOD, OD_MAX_ACCELERATION, OD_MAX_PROFILE_VELOCITY,
    OD_MODES_OF_OPERATION, OD_MODES_OF_OPERATION_DISPLAY, OD_POSITION_ACTUAL_VALUE,
    OD_PRODUCER_HEARTBEAT_TIME, OD_QUICK_STOP_DECELERATION, OD_QUICK_STOP_OPTION_CODE,
    OD_SI_UNIT_VELOCITY, OD_SOFTWARE_POSITION_LIMIT, OD_STATUSWORD, OD_SUPPORTED_DRIVE_MODES,
    OD_TARGET_POSITION, OD_VELOCITY_ACTUAL_VALUE, OperationMode,
    QUICK_STOP_OPTION_RAMP_THEN_DISABLE, State, state_from_statusword, STATE_STATUSWORD,
    StatusBit, STATUSWORD_STATE_CODING, Transition, transition_for, TRANSITIONS,)
from ppm_driver.cia402.pdo import PdoPacker, pdo_packer  # noqa: F401
