"""Bring-up against what real drives do: missing or fixed objects, units, modes, bit 12.

Every failure must surface from configure() / enable() as a ServoError naming the drive, the
object and, where it matters, the EDS file; optional objects a drive lacks are skipped with a
warning; values already set are not written again.
"""

import dataclasses
import logging
import pathlib
import re

import pytest

from ppm_driver.fake_drives import FakeDriveSet, PROFILES
from ppm_driver.servo import (DriveObjectError, DriveSystem, DriveTimeoutError, FaultCause,
                              ServoConfig, ServoConfigError, State)
from ppm_driver.servo.scaling import parse_drive_unit
from support.can_capture import Capture, wait_until
from ..vcan_scenarios import NODE_IDS, profile_config

SHIPPED_EDS = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'ppm_fake_drive.eds'


def eds_without(tmp_path: pathlib.Path, index: int, data_type: str = '') -> str:
    """Write a copy of the shipped EDS without object ``index`` (or with a new DataType)."""
    text = SHIPPED_EDS.read_text()
    section = re.compile(rf'^\[{index:04X}(sub\d+)?\]\n(?:[^\[\n].*\n|\n)*', re.M)
    if data_type:
        text = re.sub(rf'(\[{index:04X}\]\n(?:[^\[].*\n)*?)DataType=\S+',
                      rf'\1DataType={data_type}', text)
    else:
        text = section.sub('', text)
    path = tmp_path / f'without_{index:04X}.eds'
    path.write_text(text)
    return str(path)


def downloads(frames: list, node: int, index: int, subindex: int = 0) -> list:
    """Return the values (signed) of the SDO expedited downloads to one object of ``node``."""
    values = []
    for frame in frames:
        command = frame.data[0] if frame.data else 0
        if frame.can_id == 0x600 + node and command & 0xE0 == 0x20 \
                and frame.data[1] | frame.data[2] << 8 == index and frame.data[3] == subindex:
            size = 4 - (command >> 2 & 3) if command & 0x01 else 4
            values.append(int.from_bytes(frame.data[4:4 + size], 'little', signed=True))
    return values


def threads_alive(system: DriveSystem) -> bool:
    """Whether the supervisor, worker and event threads of ``system`` still run."""
    import threading
    names = {thread.name for thread in threading.enumerate()}
    return {'ppm-servo-supervisor', 'ppm-servo-worker', 'ppm-servo-events'} <= names \
        and system._core.network.notifier.exception is None


def test_mandatory_object_missing_from_the_eds(tmp_path: pathlib.Path, channel: str,
                                               capture: Capture, config: ServoConfig) -> None:
    """No 0x6060 in the EDS: refused before any frame, naming axis, key, object and EDS."""
    eds = eds_without(tmp_path, 0x6060)
    with FakeDriveSet(channel, NODE_IDS), \
            DriveSystem(dataclasses.replace(config, eds=eds)) as system:
        with pytest.raises(ServoConfigError) as raised:
            system.configure()
        message = str(raised.value)
        assert 'y1 (node 1)' in message and 'mode 8' in message
        assert '0x6060:00 (modes of operation)' in message and eds in message
        assert 'mandatory' in message and '\n' not in message
        assert all(a.phase == 'absent' for a in system.status().axes)
        assert threads_alive(system)
    assert not [f for f in capture.frames() if f.can_id == 0]


def test_optional_object_missing_from_the_eds_is_skipped(
        tmp_path: pathlib.Path, channel: str, config: ServoConfig,
        caplog: pytest.LogCaptureFixture) -> None:
    """No 0x60C5 in a vendor EDS: a warning per drive, the drives come up and enable."""
    eds = eds_without(tmp_path, 0x60C5)
    with caplog.at_level(logging.WARNING, logger='ppm_driver.servo'), \
            FakeDriveSet(channel, NODE_IDS), \
            DriveSystem(dataclasses.replace(config, eds=eds)) as system:
        system.configure()
        system.enable()
        assert [a.state for a in system.status().axes] == [State.OPERATION_ENABLED.value] * 3
        assert wait_until(lambda: sum('0x60C5' in r.getMessage() and 'unchecked' in
                                      r.getMessage() for r in caplog.records) == 3, 2.0)


def test_optional_value_outside_the_eds_type_is_skipped(
        tmp_path: pathlib.Path, channel: str, capture: Capture, config: ServoConfig,
        caplog: pytest.LogCaptureFixture) -> None:
    """0x6066 typed UNSIGNED8 in the EDS, 300 ms wanted: skipped with a warning naming both."""
    eds = eds_without(tmp_path, 0x6066, data_type='0x0005')
    axes = tuple(dataclasses.replace(a, following_error_timeout=0.3) for a in config.axes)
    with caplog.at_level(logging.WARNING, logger='ppm_driver.servo'), \
            FakeDriveSet(channel, NODE_IDS), \
            DriveSystem(dataclasses.replace(config, eds=eds, axes=axes)) as system:
        system.configure()
        assert wait_until(lambda: sum('0x6066' in r.getMessage() and '0..255' in r.getMessage()
                                      and eds in r.getMessage() for r in caplog.records) == 3,
                          2.0)
    assert all(downloads(capture.frames(), node, 0x6066) == [] for node in NODE_IDS)


def test_value_beyond_its_object_type_refused_before_anything_is_sent(
        channel: str, capture: Capture, config: ServoConfig) -> None:
    """following_error_timeout 70 s (70000 ms > UNSIGNED16): refused, no NMT sent."""
    axes = (dataclasses.replace(config.axes[0], following_error_timeout=70.0),) \
        + config.axes[1:]
    with FakeDriveSet(channel, NODE_IDS), \
            DriveSystem(dataclasses.replace(config, axes=axes)) as system:
        with pytest.raises(ServoConfigError, match=r'axes\[0\]\.following_error_timeout'):
            system.configure()
    assert not [f for f in capture.frames() if f.can_id == 0]


def test_values_already_set_are_not_written(channel: str, capture: Capture,
                                            config: ServoConfig) -> None:
    """Quick stop option 2 and index -3 are the drive's defaults: read, not written."""
    with FakeDriveSet(channel, NODE_IDS), DriveSystem(config) as system:
        system.configure()
    frames = capture.frames()
    for node in NODE_IDS:
        assert downloads(frames, node, 0x605A) == []
        assert downloads(frames, node, 0x60C2, 2) == []
        assert downloads(frames, node, 0x607F) == [500_000]     # 0.5 m/s in counts/s


def test_read_only_object_with_another_value_is_skipped(
        channel: str, config: ServoConfig, caplog: pytest.LogCaptureFixture) -> None:
    """Index -4 wanted, the drive fixes -3 (read-only): skipped with a warning, not a failure."""
    axes = tuple(dataclasses.replace(a, interpolation_time_index=-4) for a in config.axes)
    with caplog.at_level(logging.WARNING, logger='ppm_driver.servo'), \
            FakeDriveSet(channel, NODE_IDS, profile='rpm_units'), \
            DriveSystem(profile_config(dataclasses.replace(config, axes=axes),
                                       'rpm_units')) as system:
        system.configure()
        assert wait_until(lambda: any('0x60C2:02' in r.getMessage() and 'read-only at -3'
                                      in r.getMessage() for r in caplog.records), 2.0)
        assert system._core.drives[0].skipped_objects


def test_mode_display_that_never_shows_8_is_named(channel: str, config: ServoConfig) -> None:
    """A drive whose 0x6061 does not show 8: the error says so, not "safe torque off"."""
    stubborn = dataclasses.replace(PROFILES['strict'], name='stubborn',
                                   mode_display_delay_s=600.0)
    with FakeDriveSet(channel, NODE_IDS, profile=stubborn), DriveSystem(config) as system:
        with pytest.raises(DriveTimeoutError, match='0x6061 shows 0, not 8') as raised:
            system.configure()
        assert 'safe torque off' not in str(raised.value)


def test_enable_waits_for_bit_12_and_names_it(channel: str, config: ServoConfig) -> None:
    """A drive that never follows the target: enable fails on bit 12, latched, named."""
    lazy = dataclasses.replace(PROFILES['strict'], name='lazy', follow_delay_cycles=100_000)
    with FakeDriveSet(channel, NODE_IDS, profile=lazy), DriveSystem(config) as system:
        system.configure()
        with pytest.raises(DriveTimeoutError, match='bit 12') as raised:
            system.enable(timeout=1.0)
        assert 'safe torque off' not in str(raised.value)
        assert system.faulted
        assert FaultCause.ENABLE_FAILED in system.status().fault_causes


def test_velocity_unit_checked_and_converted(channel: str, capture: Capture,
                                             config: ServoConfig) -> None:
    """An rpm drive: a counts/s config is refused (0x60A9); an rpm config moves right."""
    with FakeDriveSet(channel, NODE_IDS, profile='rpm_units'):
        with DriveSystem(config) as system:
            with pytest.raises(DriveObjectError,
                               match=r'0x60A9 \(SI unit velocity\) = 0x00B44700 \(rpm\)') \
                    as raised:
                system.configure()
            assert 'write velocity_unit: rpm' in str(raised.value)
        rpm = profile_config(config, 'rpm_units')
        assert rpm.axes[0].velocity_unit == parse_drive_unit('rpm', False)
        capture.restart()
        with DriveSystem(rpm) as system:
            system.configure()
            system.enable()
            start = system.actual_positions()
            speeds = []
            for step in range(1, 101):              # 0.05 m/s on every axis
                system.wait_for_cycle(1.0)
                system.send_setpoints([p + 0.05 * step * rpm.cycle_time for p in start])
                if step > 60:
                    speeds.append(system.actual_velocities())
            middle = speeds[len(speeds) // 2]
            assert all(abs(v - 0.05) < 0.01 for v in middle), middle
    frames = capture.frames()
    # 0.5 m/s = 500000 counts/s = 500000 * 60 / 4096 rpm.
    assert downloads(frames, 1, 0x607F) == [round(500_000 * 60 / 4096)]


def limited_eds(tmp_path: pathlib.Path, index: int, low: int, high: int) -> str:
    """Write a copy of the shipped EDS whose object ``index`` accepts ``low..high`` only."""
    text = SHIPPED_EDS.read_text()
    text = re.sub(rf'(\[{index:04X}\]\n(?:[^\[\n].*\n)*)',
                  rf'\1LowLimit={low}\nHighLimit={high}\n', text, count=1)
    path = tmp_path / f'limited_{index:04X}.eds'
    path.write_text(text)
    return str(path)


def test_optional_object_outside_its_range_is_skipped_the_master_keeps_its_value(
        tmp_path: pathlib.Path, channel: str, capture: Capture, config: ServoConfig,
        caplog: pytest.LogCaptureFixture) -> None:
    """0x6066 accepting only 0 (EPOS4): not written, the master's own timeout is kept."""
    eds = limited_eds(tmp_path, 0x6066, 0, 0)
    with caplog.at_level(logging.WARNING, logger='ppm_driver.servo'), \
            FakeDriveSet(channel, NODE_IDS), \
            DriveSystem(dataclasses.replace(config, eds=eds)) as system:
        system.configure()
        system.enable()
        assert [a.state for a in system.status().axes] == [State.OPERATION_ENABLED.value] * 3
        assert wait_until(lambda: sum('0x6066' in r.getMessage() and 'range 0..0' in
                                      r.getMessage() and 'following-error check keeps' in
                                      r.getMessage() for r in caplog.records) == 3, 2.0)
        assert [d.axis.following_error_timeout for d in system._core.drives] \
            == [a.following_error_timeout for a in config.axes]
        assert all(a.following_error_timeout > 0 for a in config.axes)
        system.disable()
    assert all(downloads(capture.frames(), node, 0x6066) == [] for node in NODE_IDS)


def test_motion_limit_outside_its_range_is_clamped(
        tmp_path: pathlib.Path, channel: str, capture: Capture, config: ServoConfig,
        caplog: pytest.LogCaptureFixture) -> None:
    """0x60C5 accepting 10..32767 only: the drive gets 32767, with a warning saying so."""
    eds = limited_eds(tmp_path, 0x60C5, 10, 32767)
    with caplog.at_level(logging.WARNING, logger='ppm_driver.servo'), \
            FakeDriveSet(channel, NODE_IDS), \
            DriveSystem(dataclasses.replace(config, eds=eds)) as system:
        system.configure()
        assert wait_until(lambda: any('0x60C5' in r.getMessage() and 'clamped' in
                                      r.getMessage() for r in caplog.records), 2.0)
    assert downloads(capture.frames(), 1, 0x60C5) == [32767]


def test_probe_of_a_drive_without_0x603f(tmp_path: pathlib.Path, channel: str,
                                         config: ServoConfig) -> None:
    """No 0x603F in the EDS: the probe reads the rest, the error code is None, not a failure."""
    eds = eds_without(tmp_path, 0x603F)
    with FakeDriveSet(channel, NODE_IDS) as fakes, \
            DriveSystem(dataclasses.replace(config, eds=eds)) as system:
        assert fakes.wait_booted(2.0)
        probes = system.probe()
    assert [p.reachable for p in probes] == [True] * 3
    assert all(p.error is None and p.error_code is None for p in probes)


def test_a_drive_reporting_no_csp_is_refused_in_one_line(
        channel: str, config: ServoConfig) -> None:
    """The drive's 0x6502 lists modes 1 and 6 only (the EDS does not say): refused, one line."""
    profile = dataclasses.replace(PROFILES['strict'], supported_modes=frozenset({1, 6}))
    with FakeDriveSet(channel, NODE_IDS, profile=profile), DriveSystem(config) as system:
        with pytest.raises(DriveObjectError) as raised:
            system.configure()
    message = str(raised.value)
    assert raised.value.index == 0x6502 and '\n' not in message
    assert '0x6502' in message and '0x6060' in message and '0x00000021' in message


def test_probe_prints_the_units_the_drive_reports(channel: str, config: ServoConfig) -> None:
    """An rpm drive: the probe (ppm-servo status) shows 0x60A9 decoded, whatever the config."""
    with FakeDriveSet(channel, NODE_IDS, profile='rpm_units') as fakes, \
            DriveSystem(config) as system:
        assert fakes.wait_booted(2.0)
        probes = system.probe()
    assert all(p.reachable and '0x60A9=0x00B44700 (rpm)' in p.units for p in probes)
