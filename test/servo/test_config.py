"""Servo configuration: the shipped files load, and every bad key is named."""

import copy
import pathlib
import re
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
    """The cell config talks to can0 and requires homing; sim uses the ppm_ipc bus."""
    cell, sim = load_servo_config('servo'), load_servo_config('servo_sim')
    assert (cell.interface, cell.channel, cell.homing_required) == ('socketcan', 'can0', True)
    assert (sim.interface, sim.channel) == ('ppm_ipc', 'ppm_sim')


def test_sim_differs_from_the_cell_only_in_the_bus_and_the_fakes_model() -> None:
    """servo_sim runs the cell's timing: only bus, homing method and homing_required differ."""
    cell = yaml.safe_load(SIM.with_name('servo.yaml').read_text())
    sim = sim_mapping()
    differing = {key for key in cell.keys() | sim.keys()
                 if key != 'axes' and cell.get(key) != sim.get(key)}
    assert differing == {'interface', 'channel', 'homing_required'}
    for cell_axis, sim_axis in zip(cell['axes'], sim['axes']):
        axis_differs = {key for key in cell_axis.keys() | sim_axis.keys()
                        if cell_axis.get(key) != sim_axis.get(key)}
        assert axis_differs == {'homing_method'}
        assert sim_axis['homing_method'] == 35      # the current position: a fake knows it
    timing = load_servo_config('servo_sim')
    assert timing.cycle_time == 0.002 and timing.cycle_process
    assert [axis.following_error_limit for axis in timing.axes] == [0.005] * 3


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
    ('axes.0.following_error_timeout', 70, r'axes[0].following_error_timeout'),
    ('axes.1.velocity_unit', 'furlong/fortnight', 'axes[1].velocity_unit'),
    ('axes.1.acceleration_unit', '3 counts/s^2', 'axes[1].acceleration_unit'),
    ('axes.2.velocity_unit', 'rpm', 'axes[2].counts_per_revolution'),
    ('axes.0.interpolation_time_index', -5, 'axes[0].interpolation_time_index'),
    ('cycle_time', 0.0005, 'interpolation_time_index: -4'),
    ('cycle_time', 0.3, 'axes[0]'),
    ('latched_emcy_codes', [0x8120, 'x'], 'latched_emcy_codes'),
    ('timeouts.master_listen', -1, 'timeouts.master_listen'),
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


def test_units_and_interpolation_keys() -> None:
    """Per-axis units, counts per revolution and the interpolation index are taken."""
    data = sim_mapping()
    data['axes'][0].update(velocity_unit='0.001 rpm', acceleration_unit='rpm/s',
                           counts_per_revolution=4096)
    data['cycle_time'] = 0.0005
    for axis in data['axes']:
        axis['interpolation_time_index'] = -4
    data['latched_emcy_codes'] = [0x8120]
    config = ServoConfig.from_mapping(data)
    axis = config.axes[0]
    assert (axis.velocity_unit.name, axis.velocity_unit.exponent) == ('rpm', -3)
    assert axis.acceleration_unit.name == 'rpm/s' and axis.counts_per_revolution == 4096
    assert config.axes[1].velocity_unit.name == 'counts/s'          # the default
    assert config.latched_emcy_codes == (0x8120,)


def test_unreadable_file_is_one_clear_error(tmp_path: pathlib.Path) -> None:
    """A file that is not UTF-8 gives ServoConfigError naming it, no UnicodeDecodeError."""
    path = tmp_path / 'servo.yaml'
    path.write_bytes(b'interface: \xff\xfe socketcan\n')
    with pytest.raises(ServoConfigError, match='servo.yaml: cannot read'):
        load_servo_config(str(path))


def test_a_drive_preset_sets_the_units_of_every_axis() -> None:
    """drive_preset: copley_accelnet gives each axis 0.1 counts/s and 10 counts/s^2."""
    data = sim_mapping()
    data['drive_preset'] = 'copley_accelnet'
    for axis in data['axes']:
        axis.pop('velocity_unit', None)
        axis.pop('acceleration_unit', None)
    config = ServoConfig.from_mapping(data, str(SIM))
    assert config.drive_preset == 'copley_accelnet'
    assert {str(a.velocity_unit) for a in config.axes} == {'0.1 counts/s'}
    assert {str(a.acceleration_unit) for a in config.axes} == {'10 counts/s^2'}


def test_an_axis_key_wins_over_its_preset() -> None:
    """An axis that gives velocity_unit itself keeps it; the preset fills in the rest."""
    data = sim_mapping()
    data['drive_preset'] = 'maxon_epos4'
    for axis in data['axes']:
        axis.pop('acceleration_unit', None)
        axis.update(velocity_unit='0.001 rpm', counts_per_revolution=4096)
    config = ServoConfig.from_mapping(data, str(SIM))
    assert str(config.axes[0].velocity_unit) == '0.001 rpm'
    assert str(config.axes[0].acceleration_unit) == 'rpm/s'


def test_rpm_preset_without_counts_per_revolution_is_refused() -> None:
    """maxon_epos4 needs each axis's counts_per_revolution (the motor's, not the vendor's)."""
    data = sim_mapping()
    data['drive_preset'] = 'maxon_epos4'
    for axis in data['axes']:
        axis.pop('velocity_unit', None)
        axis.pop('acceleration_unit', None)
    with pytest.raises(ServoConfigError, match=r'axes\[0\]\.counts_per_revolution'):
        ServoConfig.from_mapping(data, str(SIM))


@pytest.mark.parametrize('preset, text, words', [
    ('no_such_vendor', None, "no preset 'no_such_vendor'"),
    ('bad.yaml', 'axis_defaults:\n  node_id: 4\n', 'axis_defaults.node_id'),
    ('bad.yaml', 'axis_defaults: {}\nvendor: x\n', 'unknown key vendor'),
    ('missing.yaml', None, 'no file missing.yaml'),
])
def test_bad_presets_are_named(tmp_path: pathlib.Path, preset: str, text: str,
                               words: str) -> None:
    """An unknown preset, a preset setting a per-axis key or an unknown key: named."""
    if text is not None:
        (tmp_path / preset).write_text(text)
    data = sim_mapping()
    data['drive_preset'] = preset
    with pytest.raises(ServoConfigError, match=re.escape(words)):
        ServoConfig.from_mapping(data, str(tmp_path / 'servo.yaml'))


def test_shipped_presets_are_valid() -> None:
    """Every shipped preset loads over servo_sim.yaml's axes."""
    presets = sorted((SIM.parent / 'drives').glob('*.yaml'))
    assert {p.stem for p in presets} >= {'maxon_epos4', 'copley_accelnet'}
    for preset in presets:
        data = sim_mapping()
        data['drive_preset'] = preset.stem
        for axis in data['axes']:
            axis.pop('velocity_unit', None)
            axis.pop('acceleration_unit', None)
            axis['counts_per_revolution'] = 4096
        assert ServoConfig.from_mapping(data, str(SIM)).drive_preset == preset.stem
