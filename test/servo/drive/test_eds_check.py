"""The drive's file decides: what the EDS/DCF lacks or refuses is known before any write.

Config load (``eds:`` named) refuses a drive without CSP, a mandatory object the file lacks,
a required value outside the file's range, and a velocity unit the file states otherwise,
in one line naming the axis, the key, the object, the range and the file.  Optional objects
outside their range are skipped or clamped, and the master's own checks keep their values.
"""

import copy
import dataclasses
from fractions import Fraction
import pathlib
import re
from typing import Any, Dict

import pytest
import yaml

from ppm_driver.servo import DriveSystem, ServoConfig, ServoConfigError
from ppm_driver.servo.drive.eds_check import Fit, fitted_writes, eds_capabilities
from ppm_driver.servo.drive.drive_units import factor_notes, position_factor
from ppm_driver.servo.scaling import parse_drive_unit
from support.vendor_files import COPLEY, EPOS4, SHIPPED_EDS, vendor_file

CELL = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'servo.yaml'
#: Encoder increments per motor revolution of the axes in these tests.
COUNTS_PER_REVOLUTION = 4096


def cell_mapping(eds: pathlib.Path, preset: str = '', **axis_keys: Any) -> Dict[str, Any]:
    """Return the shipped servo.yaml with another EDS (and a preset instead of its units)."""
    data = copy.deepcopy(yaml.safe_load(CELL.read_text()))
    data['eds'] = str(eds)
    if preset:
        data['drive_preset'] = preset
    for axis in data['axes']:
        if preset:
            axis.pop('velocity_unit', None)
            axis.pop('acceleration_unit', None)
        axis.update(axis_keys)
    return data


def edited_eds(tmp_path: pathlib.Path, index: str, **keys: str) -> pathlib.Path:
    """Write the shipped EDS with keys of section ``[index]`` set (added when absent)."""
    text = SHIPPED_EDS.read_text()
    match = re.search(rf'^\[{index}\]\n(?:[^\[\n].*\n)*', text, re.M)
    section = match[0]
    for key, value in keys.items():
        if re.search(rf'^{key}=', section, re.M):
            section = re.sub(rf'^{key}=.*$', f'{key}={value}', section, flags=re.M)
        else:
            section += f'{key}={value}\n'
    path = tmp_path / f'edited_{index}.eds'
    path.write_text(text[:match.start()] + section + text[match.end():])
    return path


def refusal(data: Dict[str, Any]) -> str:
    """Return the one-line message of the ServoConfigError the mapping raises at load."""
    with pytest.raises(ServoConfigError) as raised:
        ServoConfig.from_mapping(data, 'servo.yaml')
    message = str(raised.value)
    assert '\n' not in message
    return message


def test_epos4_in_counts_is_refused_with_the_unit_to_write() -> None:
    """The EPOS4 DCF states rpm (0x60A9 = 0x00B44700): the counts/s cell config is refused."""
    path = vendor_file(EPOS4)
    message = refusal(cell_mapping(path))
    assert 'axes[0] (y1)' in message and str(path) in message
    assert '0x60A9 (SI unit velocity) = 0x00B44700 (rpm)' in message
    assert 'write velocity_unit: rpm' in message and 'acceleration_unit: rpm/s' in message


def test_epos4_with_its_preset_loads_and_skips_6066() -> None:
    """maxon_epos4 preset: loads; 0x6066 (0..0) is skipped, the master keeps its 10 ms."""
    path = vendor_file(EPOS4)
    config = ServoConfig.from_mapping(
        cell_mapping(path, 'maxon_epos4', counts_per_revolution=COUNTS_PER_REVOLUTION),
        'servo.yaml')
    assert config.axes[0].velocity_unit == parse_drive_unit('rpm', False)
    assert config.axes[0].acceleration_unit == parse_drive_unit('rpm/s', True)
    fitted = {(f.write.obj.index, f.write.obj.subindex): f
              for f in fitted_writes(config, 0, eds_capabilities(path))}
    timeout = fitted[(0x6066, 0)]
    assert timeout.fit is Fit.SKIP and 'range 0..0' in timeout.reason
    assert str(path) in timeout.reason
    assert fitted[(0x607C, 0)].fit is Fit.SKIP            # no home offset on EPOS4
    assert fitted[(0x60C2, 1)].fit is Fit.WRITE           # 2 ms within 0..100
    assert config.axes[0].following_error_timeout == 0.01  # the master's own check


def test_copley_with_its_preset_loads() -> None:
    """copley_accelnet preset: 0.1 counts/s and 10 counts/s^2; the file has no limits."""
    path = vendor_file(COPLEY)
    config = ServoConfig.from_mapping(cell_mapping(path, 'copley_accelnet'), 'servo.yaml')
    axis = config.axes[0]
    assert axis.velocity_unit == parse_drive_unit('0.1 counts/s', False)
    assert axis.acceleration_unit == parse_drive_unit('10 counts/s^2', True)
    assert axis.scaling.speed_to_drive(0.5) == 5_000_000     # 0.5 m/s at 1e6 counts/m
    fits = {f.fit for f in fitted_writes(config, 0, eds_capabilities(path))}
    assert fits == {Fit.WRITE}


def test_a_drive_without_csp_is_refused_naming_6502_and_6060(tmp_path: pathlib.Path) -> None:
    """0x6502 without bit 7: one line naming 0x6502 and 0x6060, and the file."""
    path = edited_eds(tmp_path, '6502', DefaultValue='0x00000021', LowLimit='0x21',
                      HighLimit='0x21')
    message = refusal(cell_mapping(path))
    assert '0x6502' in message and '0x6060' in message and str(path) in message
    assert 'cyclic synchronous position' in message


def test_a_mandatory_value_outside_the_file_range_is_refused(tmp_path: pathlib.Path) -> None:
    """0x6060 limited to -128..7: mode 8 refused, naming axis, key, object, range, file."""
    path = edited_eds(tmp_path, '6060', HighLimit='7')
    message = refusal(cell_mapping(path))
    assert 'y1 (node 1)' in message and 'mode 8' in message
    assert '0x6060:00 (Modes of operation) range -128..7' in message and str(path) in message


def test_motion_limits_are_clamped_into_the_file_range(tmp_path: pathlib.Path) -> None:
    """0x60C5 accepting 10..32767 only: 6 m/s^2 (6e6 counts/s^2) is clamped to 32767."""
    path = edited_eds(tmp_path, '60C5', LowLimit='10', HighLimit='32767')
    config = ServoConfig.from_mapping(cell_mapping(path), 'servo.yaml')
    fitted = {f.write.obj.index: f for f in fitted_writes(config, 0, eds_capabilities(path))}
    clamp = fitted[0x60C5]
    assert clamp.fit is Fit.CLAMP and clamp.write.value == 32767
    assert '10..32767' in clamp.reason and str(path) in clamp.reason
    assert config.axes[0].max_acceleration == 6.0


def test_an_object_read_only_in_the_file_is_read_not_written(tmp_path: pathlib.Path) -> None:
    """0x605A read-only in the file: read and compared at bring-up, never written."""
    path = edited_eds(tmp_path, '605A', AccessType='ro')
    config = ServoConfig.from_mapping(cell_mapping(path), 'servo.yaml')
    fitted = {f.write.obj.index: f for f in fitted_writes(config, 0, eds_capabilities(path))}
    assert fitted[0x605A].fit is Fit.READ_ONLY


def test_an_unloadable_eds_is_one_line_naming_the_file_and_line(tmp_path: pathlib.Path) -> None:
    """An EDS canopen cannot load: ServoConfigError ``eds: <file>:<line>: ...`` at load."""
    path = edited_eds(tmp_path, '6066', DataType='six')
    line = next(n for n, text in enumerate(path.read_text().splitlines(), start=1)
                if text == 'DataType=six')
    message = refusal(cell_mapping(path))
    assert message.startswith(f'eds: {path}:{line}: ')


def test_factor_group_not_one_to_one_is_said() -> None:
    """4096 increments per revolution, no gear, feed 1 rev: position units are not counts."""
    scaled = {0x608F: Fraction(4096), 0x6091: Fraction(1), 0x6092: Fraction(1),
              0x6096: Fraction(1, 10)}
    assert position_factor(scaled) == 4096
    notes = factor_notes(scaled)
    assert any('counts_per_metre counts position units' in note for note in notes)
    assert any('0x6096' in note and 'velocity_unit' in note for note in notes)
    identity = {0x608F: Fraction(4096), 0x6092: Fraction(4096)}
    assert factor_notes(identity) == [] and factor_notes({}) == []


def test_drive_system_refuses_an_unloadable_eds_in_one_line(tmp_path: pathlib.Path,
                                                            config: ServoConfig) -> None:
    """DriveSystem.open with an EDS canopen cannot load: ServoConfigError, file and line."""
    path = edited_eds(tmp_path, '6066', DataType='six')
    system = DriveSystem(dataclasses.replace(config, eds=str(path)))
    with pytest.raises(ServoConfigError, match=rf'^eds: {re.escape(str(path))}:\d+: '):
        system.open()
    system.close()


def test_a_velocity_unit_fixed_by_the_file_is_checked_at_load(tmp_path: pathlib.Path) -> None:
    """0x60A9 fixed at rpm by the file's limits: counts/s refused, rpm accepted."""
    path = edited_eds(tmp_path, '60A9', DefaultValue='0x00B44700', LowLimit='0x00B44700',
                      HighLimit='0x00B44700')
    assert 'write velocity_unit: rpm' in refusal(cell_mapping(path))
    rpm = cell_mapping(path, velocity_unit='rpm', acceleration_unit='rpm/s',
                       counts_per_revolution=COUNTS_PER_REVOLUTION)
    assert ServoConfig.from_mapping(rpm, 'servo.yaml').axes[0].velocity_unit.name == 'rpm'
