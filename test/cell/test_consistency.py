"""The geometry x motion x servo checks: refused by the setting's name, before anything moves."""

import dataclasses
from types import SimpleNamespace

import pytest

from ppm_driver import kinematics, servo
from ppm_driver.cell.consistency import check_consistency, check_named_poses_within_limits
from ppm_driver.cell.errors import CellConfigError


def _cell(geometry, homing_offsets, control_rate=500.0, max_velocity=(0.4,) * 3):
    """Return (geometry, motion config, servo config) of a cell with these settings."""
    config = servo.load_servo_config('servo_sim')
    axes = tuple(dataclasses.replace(axis, homing_offset=float(offset))
                 for axis, offset in zip(config.axes, homing_offsets))
    servo_config = dataclasses.replace(config, axes=axes, cycle_time=0.002)
    limits = SimpleNamespace(max_velocity=max_velocity, max_acceleration=(4.0,) * 3)
    motion_config = SimpleNamespace(control_rate=control_rate, joint_limits=limits)
    return geometry, motion_config, servo_config


def test_bringup_refuses_a_stream_rate_other_than_the_sync_rate():
    """Streaming below the SYNC rate or above the drives' limits is refused by name."""
    geometry = kinematics.load_geometry('sorting_cell')
    home = kinematics.solve_inverse(geometry, geometry.named_poses['home']).as_array()
    with pytest.raises(CellConfigError, match="'rates.stream_hz'"):
        check_consistency(*_cell(geometry, home, control_rate=250.0))
    check_consistency(*_cell(geometry, home))
    with pytest.raises(CellConfigError, match="'limits.max_velocity'"):
        check_consistency(*_cell(geometry, home, max_velocity=(0.4, 9.0, 0.4)))


@pytest.mark.parametrize('offsets, fragment', [
    ((0.0, 1.4, 0.0), 'no configuration of geometry'),
    ((0.0, 0.0, 0.0), 'not in the working mode'),
    ((-0.16, 0.67, 0.3), 'not in the working mode'),
])
def test_bringup_refuses_homing_offsets_that_are_no_usable_configuration(offsets, fragment):
    """Where homing ends, motion starts: the offsets must be a configuration of the modes."""
    geometry = kinematics.load_geometry('sorting_cell')
    with pytest.raises(CellConfigError, match=fragment):
        check_consistency(*_cell(geometry, offsets))


def test_named_poses_outside_the_software_limits_are_refused():
    """A named pose whose joints lie outside a drive's software limits is refused by name."""
    geometry = kinematics.load_geometry('sorting_cell')
    config = servo.load_servo_config('servo_sim')
    check_named_poses_within_limits(geometry, config)
    narrow = dataclasses.replace(config, axes=tuple(
        dataclasses.replace(axis, lower_limit=0.0, upper_limit=0.0) for axis in config.axes))
    with pytest.raises(CellConfigError, match='outside the drive\'s software limits'):
        check_named_poses_within_limits(geometry, narrow)


def test_a_disagreement_is_a_value_error_of_the_cell():
    """The nodes' start-up reports it in one line like any configuration error."""
    assert issubclass(CellConfigError, ValueError)
