"""Motion config: the shipped file loads, bad input is refused with the key named."""

import copy

import pytest
import yaml

from ppm_driver.config_paths import find_config
from ppm_driver.motion.config import (
    check_speed_scaling, Limits, load_motion_config, MotionConfig)
from ppm_driver.motion.errors import InvalidTargetError, MotionConfigError


def _shipped_mapping():
    return yaml.safe_load(find_config('motion.yaml').read_text())


def test_shipped_config_loads_with_defaults():
    """config/motion.yaml loads with a 250 Hz default rate."""
    config = load_motion_config('motion')
    assert config.control_rate == 250.0
    assert config.cycle_time == pytest.approx(0.004)
    assert len(config.joint_limits.max_velocity) == 3
    assert all(v > 0 for v in config.task_limits.max_jerk)
    assert 0.0 < config.speed_scaling <= 1.0
    assert 0.0 < config.min_speed_scaling <= config.speed_scaling
    assert 0.0 < config.max_plan_duration <= 3600.0


def test_millimetre_lengths_scale_but_angles_do_not():
    """length_unit mm scales lengths by 1e-3 and leaves radians alone."""
    data = _shipped_mapping()
    data['length_unit'] = 'mm'
    data['joint_limits']['max_velocity'] = [2000.0, 2000.0, 2000.0]
    data['task_limits']['max_velocity'] = [1500.0, 1500.0, 6.0]
    config = MotionConfig.from_mapping(data)
    assert config.joint_limits.max_velocity == pytest.approx((2.0, 2.0, 2.0))
    assert config.task_limits.max_velocity == pytest.approx((1.5, 1.5, 6.0))


@pytest.mark.parametrize('path, value, key', [
    (('control_rate',), 0.0, 'control_rate'),
    (('control_rate',), 1e6, 'control_rate'),
    (('joint_limits', 'max_velocity'), [1.0, -1.0, 1.0], 'joint_limits.max_velocity[1]'),
    (('joint_limits', 'max_jerk'), [1.0, 1.0], 'joint_limits.max_jerk'),
    (('task_limits', 'max_acceleration'), 'fast', 'task_limits.max_acceleration'),
    (('speed_scaling',), 1.5, 'speed_scaling'),
    (('speed_scaling',), 0.01, 'speed_scaling 0.01 is below min_speed_scaling'),
    (('min_speed_scaling',), 0.0, 'min_speed_scaling'),
    (('min_speed_scaling',), 'slow', 'min_speed_scaling'),
    (('max_plan_duration',), -1.0, 'max_plan_duration'),
    (('max_plan_duration',), 1e5, 'max_plan_duration'),
    (('tolerances', 'goal_time'), -1.0, 'tolerances.goal_time'),
    (('singularity', 'slowdown_safety'), 0.0, 'singularity.slowdown_safety'),
    (('length_unit',), 'inch', 'length_unit'),
])
def test_bad_values_name_the_key(path, value, key):
    """Every bad value is refused with its key in the message."""
    data = copy.deepcopy(_shipped_mapping())
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    with pytest.raises(MotionConfigError, match=key.replace('[', r'\[').replace(']', r'\]')):
        MotionConfig.from_mapping(data)


def test_missing_and_unknown_keys_are_refused():
    """Missing and misspelt keys are refused by name."""
    data = _shipped_mapping()
    del data['joint_limits']['max_jerk']
    with pytest.raises(MotionConfigError, match='joint_limits.max_jerk'):
        MotionConfig.from_mapping(data)
    data = _shipped_mapping()
    data['joint_limit'] = {}
    with pytest.raises(MotionConfigError, match='joint_limit'):
        MotionConfig.from_mapping(data)


def test_unknown_name_is_a_config_error():
    """An unknown config name is a MotionConfigError naming it."""
    with pytest.raises(MotionConfigError, match='no_such_motion_config'):
        load_motion_config('no_such_motion_config')


def test_time_scaling_scales_each_derivative_by_its_power():
    """Time scaling s gives v*s, a*s^2, j*s^3."""
    limits = Limits((2.0, 2.0, 2.0), (10.0, 10.0, 10.0), (100.0, 100.0, 100.0))
    scaled = limits.time_scaled(0.5)
    assert scaled.max_velocity == pytest.approx((1.0,) * 3)
    assert scaled.max_acceleration == pytest.approx((2.5,) * 3)
    assert scaled.max_jerk == pytest.approx((12.5,) * 3)


@pytest.mark.parametrize('value', [0.0, -0.1, 1.01, float('nan'), True, '0.5'])
def test_speed_scaling_outside_zero_one_is_refused(value):
    """Speed scaling outside (0, 1] (or not a number) is refused."""
    with pytest.raises(InvalidTargetError):
        check_speed_scaling(value)
    assert check_speed_scaling(0.25) == 0.25
