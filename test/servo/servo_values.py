"""The servo configuration the servo tests are written against.

``servo_sim`` with fixed axis values (+-0.8 m software limits, 0.5 m/s, 5 m/s^2, homing offset
0), so that the figures the tests assert (counts written, limits refused) do not move when the
shipped cell's limits change.
"""

import dataclasses

from ppm_driver.servo import load_servo_config, ServoConfig

AXIS_VALUES = {'lower_limit': -0.8, 'upper_limit': 0.8, 'max_velocity': 0.5,
               'max_acceleration': 5.0, 'homing_offset': 0.0}


def fixed_servo_config() -> ServoConfig:
    """Return servo_sim with AXIS_VALUES on every axis."""
    config = load_servo_config('servo_sim')
    return dataclasses.replace(config, axes=tuple(dataclasses.replace(axis, **AXIS_VALUES)
                                                  for axis in config.axes))
