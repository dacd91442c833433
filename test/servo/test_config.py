"""Servo configuration: the shipped files load, and every bad key is named."""

import copy
import pathlib
from typing import Any, Dict

import pytest
import yaml

from ppm_driver.servo import load_servo_config, ServoConfig, ServoConfigError
from ppm_driver.servo.config import MAX_HEARTBEAT_LOSS_PERIODS

SIM = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'servo_sim.yaml'


def sim_mapping() -> Dict[str, Any]:
    """Return the parsed servo_sim.yaml."""
    return yaml.safe_load(SIM.read_text())


@pytest.mark.parametrize('name', ['servo', 'servo_sim'])
def test_shipped_configs_load(name: str) -> None:
    """Both shipped configs load, with three axes and a resolvable EDS."""
    config = load_servo_config(name)
    assert config.axis_names == ('y1', 'y2', 'y3')
    assert [axis.node_id for axis in config.axes] == [1, 2, 3]
    assert config.eds_path().is_file()
    assert config.heartbeat_timeout <= MAX_HEARTBEAT_LOSS_PERIODS * config.heartbeat_period


def test_cell_config_is_for_socketcan() -> None:
    """The cell config talks to can0 and requires homing; sim uses the virtual bus."""
    cell, sim = load_servo_config('servo'), load_servo_config('servo_sim')
    assert (cell.interface, cell.channel, cell.homing_required) == ('socketcan', 'can0', True)
    assert sim.interface == 'virtual'


def test_millimetre_lengths() -> None:
    """length_unit: mm scales limits, offsets, speeds and windows to metres."""
    data = sim_mapping()
    data['length_unit'] = 'mm'
    data['axes'][0].update(lower_limit=-200, upper_limit=300, homing_offset=12.5,
                           following_error_limit=4)
    axis = ServoConfig.from_mapping(data).axes[0]
    assert (axis.lower_limit, axis.upper_limit) == pytest.approx((-0.2, 0.3))
    assert axis.homing_offset == pytest.approx(0.0125)
    assert axis.following_error_limit == pytest.approx(0.004)


def _broken(path: str, value: Any) -> Dict[str, Any]:
    data = copy.deepcopy(sim_mapping())
    target = data
    keys = path.split('.')
    for key in keys[:-1]:
        target = target[int(key)] if isinstance(target, list) else target[key]
    if value is KeyError:
        del target[keys[-1]]
    else:
        target[keys[-1]] = value
    return data


@pytest.mark.parametrize('path, value, named', [
    ('cycle_tme', 0.002, 'cycle_tme'),
    ('cycle_time', -1, 'cycle_time'),
    ('cycle_time', 'fast', 'cycle_time'),
    ('bitrate', 2_000_000, 'bitrate'),
    ('interface', KeyError, 'interface'),
    ('heartbeat_loss_periods', 3.5, 'heartbeat_loss_periods'),
    ('master_node_id', 2, 'master_node_id'),
    ('drive_consumer_timeout', 0.05, 'drive_consumer_timeout'),
    ('timeouts.boot', 0, 'timeouts.boot'),
    ('timeouts.bogus', 1.0, 'timeouts.bogus'),
    ('axes.1.node_id', 1, 'node_id'),
    ('axes.0.name', 'y2', 'names'),
    ('axes.0.direction', 0, 'axes[0].direction'),
    ('axes.2.upper_limit', -1.5, 'axes[2].lower_limit'),
    ('axes.2.speed', 1.0, 'axes[2].speed'),
    ('axes.0.counts_per_metre', 1e10, 'axes[0].counts_per_metre'),
    ('length_unit', 'inch', 'length_unit'),
    ('velocity_pdo', 'yes', 'velocity_pdo'),
    ('python_switch_interval', 0.5, 'python_switch_interval'),
])
def test_bad_values_name_the_key(path: str, value: Any, named: str) -> None:
    """Each bad or unknown key raises ServoConfigError whose message names it."""
    with pytest.raises(ServoConfigError, match=named.replace('[', r'\[').replace(']', r'\]')):
        ServoConfig.from_mapping(_broken(path, value), source='test.yaml')


def test_axes_count_checked() -> None:
    """The mechanism has three sliders: two axes are refused."""
    data = sim_mapping()
    data['axes'] = data['axes'][:2]
    with pytest.raises(ServoConfigError, match='3 axes'):
        ServoConfig.from_mapping(data)


def test_missing_file() -> None:
    """An unknown name is neither a file nor a shipped config."""
    with pytest.raises(ServoConfigError, match='no_such_servo'):
        load_servo_config('no_such_servo')


def test_axis_lookup_and_bus_override() -> None:
    """Axes are found by name or index; with_bus changes only interface and channel."""
    config = load_servo_config('servo_sim')
    assert config.axis('y2') is config.axes[1] and config.axis(2) is config.axes[2]
    with pytest.raises(ServoConfigError, match='y9'):
        config.axis('y9')
    moved = config.with_bus('socketcan', 'vcan0')
    assert (moved.interface, moved.channel, moved.axes) == ('socketcan', 'vcan0', config.axes)
