"""The servo configuration the servo tests are written against.

``servo_sim`` with fixed axis values (+-0.8 m software limits, 0.5 m/s, 5 m/s^2, homing offset
0, 20 mm / 50 ms following error window, y2 reversed so that the sign handling is exercised)
and generous supervision (the in-process fakes share the test's interpreter on a loaded
machine), so that the figures the tests assert (counts written, limits refused) do not move
when the shipped cell's values change.
"""

import dataclasses

from ppm_driver.servo import load_servo_config, ServoConfig

AXIS_VALUES = {'lower_limit': -0.8, 'upper_limit': 0.8, 'max_velocity': 0.5,
               'max_acceleration': 5.0, 'homing_offset': 0.0, 'following_error_limit': 0.02,
               'following_error_timeout': 0.05}
#: Direction of each axis: y2 counts down as it moves up.
DIRECTIONS = (1, -1, 1)
#: Supervision periods [s] of the tests (the cell: 0.1, 0.35, 0.1).
SUPERVISION = {'heartbeat_period': 0.2, 'drive_consumer_timeout': 1.0, 'pdo_timeout': 0.5}
#: Bring-up timeouts [s] of the tests (the cell: boot 10, homing 60).
TIMEOUTS = {'boot': 2.0, 'homing': 10.0}


def fixed_servo_config() -> ServoConfig:
    """Return servo_sim with the fixed values above (bus: the shipped one)."""
    config = load_servo_config('servo_sim')
    return dataclasses.replace(
        config, axes=tuple(dataclasses.replace(axis, direction=direction, **AXIS_VALUES)
                           for axis, direction in zip(config.axes, DIRECTIONS)),
        timeouts=dataclasses.replace(config.timeouts, **TIMEOUTS), **SUPERVISION)
