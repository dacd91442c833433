"""The master against fakes built from real vendors' files, with the shipped configuration.

For each EDS/DCF file in ``../shared/drives``: three fake drives built from that file on one
virtual bus (:class:`~ppm_driver.fake_drives.FakeDriveSet` with ``drive_file``, in the
vendor's documented units), driven by a :class:`~ppm_driver.servo.DriveSystem` whose config
is the shipped ``config/servo.yaml`` with that vendor's preset (``drive_preset``, ``eds``: the
file, the encoder resolution where the preset needs one, and without the axes' own unit keys,
which would win over the preset's) and the bus changed, stretched by the time scale every
in-process servo test uses.  The velocity, deceleration and homing speed the drives took
are checked in counts: a unit the master gets wrong shows as a factor.  Steps, with the
state checked after each: configure, home, enable, a CSP move, a quick stop in the middle of
a move (QUICK STOP ACTIVE seen on the bus), enable again and move back, a drive fault and its
reset, enable, disable.  A drive that cannot do CSP (the same file with bit 7 of 0x6502
cleared) is refused in one line naming 0x6502 and 0x6060, and its fake refuses mode 8.
Without ``../shared`` (a user's clone) the tests skip, saying so.
"""

import dataclasses
import pathlib
import re
from typing import Dict, List, Sequence, Tuple

from canopen.sdo import SdoAbortedError
import pytest
import yaml

from ppm_driver.config_paths import find_config
from ppm_driver.device_file import DeviceCapabilities
from ppm_driver.fake_drives import FakeDriveSet, FaultKind, PROFILES
from ppm_driver.servo import (AxisConfig, DriveSystem, FaultCause, ServoConfig,
                              ServoConfigError, State)
from ppm_driver.servo.cli import trapezoid
from support.can_capture import Capture, wait_until
from support.vendor_files import COPLEY, EPOS4, VENDOR_DRIVES, vendor_file
from .test_conformance import quick_stop_seen
from .vcan_scenarios import NODE_IDS, scaled_config, TEST_TIME_SCALE

#: The preset of each vendor's file (config/drives/<preset>.yaml).
PRESETS = {EPOS4: 'maxon_epos4', COPLEY: 'copley_accelnet'}
#: The axis keys of servo.yaml that a preset gives instead (the shipped file's are counts/s).
PRESET_KEYS = ('velocity_unit', 'acceleration_unit')
#: Units of each vendor's drives, as their manuals give them, for the fakes (a file states
#: at most the velocity unit, 0x60A9): counts/s per velocity unit, counts/s^2 per
#: acceleration unit.
FAKE_UNITS = {COPLEY: {'velocity_unit_counts': 0.1, 'acceleration_unit_counts': 10.0}}
#: EPOS4's digital incremental encoder 1, number of pulses per revolution (0x3010:01), and
#: the increments per pulse of a quadrature encoder.
EPOS4_ENCODER_PULSES, QUADRATURE = (0x3010, 1), 4
#: Mechanical stroke of the fake sliders [counts]: +-1.5 m at the shipped 1 count/um.
STROKE = (-1_500_000, 1_500_000)
#: The sliders start this far above their homing switch [counts] (a short homing run).
ABOVE_SWITCH = 2_000
#: Longest wait for a state or a fault [s].
WAIT_S = 3.0 * TEST_TIME_SCALE
#: Moves of the three axes [m] and their speed [m/s] and acceleration [m/s^2].
MOVE_BY = (0.02, -0.015, 0.025)
SPEED, ACCELERATION = 0.05, 0.5
#: The quick stop comes after this share of a move's setpoints.
QUICK_STOP_AT = 0.5
#: A move stopped in its middle ends at least this far from its start and its goal [m].
STOPPED_BEFORE = 0.002


def vendor_files() -> List[str]:
    """Return the names of the EDS/DCF files in ../shared/drives (the known two if absent)."""
    found = sorted(path.name for path in VENDOR_DRIVES.glob('*')
                   if path.suffix.lower() in ('.eds', '.dcf')) if VENDOR_DRIVES.is_dir() else []
    return found or [EPOS4, COPLEY]


def vendor_config(name: str, path: pathlib.Path, channel: str) -> ServoConfig:
    """Return config/servo.yaml with the vendor's preset and file, on the test's bus."""
    data = yaml.safe_load(find_config('servo.yaml').read_text(encoding='utf-8'))
    if name not in PRESETS:
        pytest.fail(f'{name}: no preset known for this file; add it to PRESETS')
    data.update(drive_preset=PRESETS[name], eds=str(path))
    for axis in data['axes']:
        for key in PRESET_KEYS:
            axis.pop(key, None)          # an axis's own unit keys would win over the preset's
    if name == EPOS4:
        pulses = DeviceCapabilities.from_file(path).object(*EPOS4_ENCODER_PULSES).initial
        for axis in data['axes']:
            axis['counts_per_revolution'] = QUADRATURE * pulses
    config = ServoConfig.from_mapping(data, source=f'servo.yaml + {PRESETS[name]}')
    return scaled_config(config.with_bus('virtual', channel), TEST_TIME_SCALE)


def fake_units(name: str, config: ServoConfig) -> Dict[str, object]:
    """Return the profile fields of the vendor's units for the fakes."""
    units: Dict[str, object] = dict(FAKE_UNITS.get(name, {}))
    counts_per_revolution = config.axes[0].counts_per_revolution
    if counts_per_revolution:
        units['counts_per_revolution'] = round(counts_per_revolution)
    return units


def written_in_counts(fakes: FakeDriveSet, node_id: int) -> Tuple[float, float, float]:
    """Return 0x607F, 0x6085 and 0x6099:01 as the drive took them, in counts/s and counts/s^2."""
    profile = fakes.profile
    return (fakes[node_id].parameter(0x607F) * profile.counts_per_velocity_unit,
            fakes[node_id].parameter(0x6085) * profile.counts_per_acceleration_unit,
            fakes[node_id].parameter(0x6099, 1) * profile.counts_per_velocity_unit)


def as_counts(axis: AxisConfig) -> Tuple[float, float, float]:
    """Return an axis's max velocity, quick stop deceleration and homing speed in counts."""
    return (axis.max_velocity * axis.counts_per_metre,
            axis.quick_stop_deceleration * axis.counts_per_metre,
            axis.homing_speed * axis.counts_per_metre)


def states(system: DriveSystem) -> List[str]:
    """Return the CiA 402 state names of the three axes."""
    return [axis.state for axis in system.status().axes]


class Move:
    """A trapezoid move of every axis by ``offsets`` [m] from where the axes are."""

    def __init__(self, system: DriveSystem, fakes: FakeDriveSet, config: ServoConfig,
                 offsets: Sequence[float]) -> None:
        self.system, self.fakes, self.config = system, fakes, config
        self.start = system.actual_positions()
        self.start_counts = [fakes[n].position for n in NODE_IDS]
        self.targets = [p + d for p, d in zip(self.start, offsets)]
        self.paths = [list(trapezoid(s, g, SPEED, ACCELERATION, config.cycle_time))
                      for s, g in zip(self.start, self.targets)]

    def stream(self, share: float = 1.0) -> None:
        """Send the first ``share`` of the setpoints, one per cycle."""
        steps = max(len(path) for path in self.paths)
        for step in range(round(steps * share)):
            self.system.wait_for_cycle(1.0)
            self.system.send_setpoints([path[min(step, len(path) - 1)] for path in self.paths])

    def reached(self) -> bool:
        """Whether master and drives are at the targets within the following error window.

        The drives' positions are checked as distances moved: without 0x607C the master, not
        the drive, holds the homing offset.
        """
        axes = self.config.axes
        master = all(abs(a - t) <= axis.following_error_limit for a, t, axis in
                     zip(self.system.actual_positions(), self.targets, axes))
        drives = all(abs(self.fakes[n].position - c - axis.scaling.position_to_counts(t - s))
                     <= axis.following_error_limit * axis.counts_per_metre
                     for n, c, axis, s, t in zip(NODE_IDS, self.start_counts, axes,
                                                 self.start, self.targets))
        return master and drives


@pytest.mark.parametrize('name', vendor_files())
def test_master_against_fakes_built_from_the_vendor_file(
        name: str, channel: str, capture: Capture) -> None:
    """Configure, home, enable, move, quick stop mid-move, re-enable, fault reset, disable."""
    path = vendor_file(name)
    config = vendor_config(name, path, channel)
    profile = dataclasses.replace(PROFILES['strict'], **fake_units(name, config))
    switch = STROKE[0] + (STROKE[1] - STROKE[0]) // 100      # the fakes' default switch
    with FakeDriveSet(channel, NODE_IDS, drive_file=str(path), profile=profile,
                      stroke=STROKE, initial_positions={
                          n: switch + ABOVE_SWITCH for n in NODE_IDS}) as fakes, \
            DriveSystem(config) as system:
        system.configure()
        assert states(system) == [State.SWITCHED_ON.value] * 3, system.faults()
        assert [fakes[n].nmt_state for n in NODE_IDS] == ['OPERATIONAL'] * 3
        for node_id, axis in zip(NODE_IDS, config.axes):
            assert written_in_counts(fakes, node_id) == pytest.approx(
                as_counts(axis), rel=0.01), axis.name      # the drive's units, not counts/s
        system.home()
        homed = [axis.homing_offset for axis in config.axes]
        assert all(axis.homed for axis in system.status().axes)
        assert all(abs(a - h) <= axis.following_error_limit for a, h, axis in
                   zip(system.actual_positions(), homed, config.axes)), \
            (system.actual_positions(), homed)
        system.enable()
        assert states(system) == [State.OPERATION_ENABLED.value] * 3
        move = Move(system, fakes, config, MOVE_BY)
        move.stream()
        assert wait_until(move.reached, WAIT_S), (system.actual_positions(), move.targets)
        # Quick stop in the middle of a move: QUICK STOP ACTIVE on the bus, then stopped.
        back = Move(system, fakes, config, [-d for d in MOVE_BY])
        back.stream(share=QUICK_STOP_AT)
        halfway = system.actual_positions()
        stopped_from = len(capture.frames())
        system.quick_stop()
        assert wait_until(lambda: states(system) == [State.SWITCH_ON_DISABLED.value] * 3,
                          WAIT_S), states(system)
        assert all(quick_stop_seen(capture.frames(), n, stopped_from) for n in NODE_IDS)
        assert all(fakes[n].model.velocity == 0.0 for n in NODE_IDS)
        stopped = system.actual_positions()
        assert all(min(s, t) + STOPPED_BEFORE <= p <= max(s, t) - STOPPED_BEFORE
                   for p, s, t in zip(stopped, back.start, back.targets)), (stopped, back.targets)
        assert all(abs(p - h) <= axis.following_error_limit
                   for p, h, axis in zip(stopped, halfway, config.axes)), (stopped, halfway)
        # Enable again where the axes stopped, and finish the move back.
        system.enable()
        assert states(system) == [State.OPERATION_ENABLED.value] * 3
        rest = Move(system, fakes, config,
                    [t - p for t, p in zip(back.targets, system.actual_positions())])
        rest.stream()
        assert wait_until(rest.reached, WAIT_S), (system.actual_positions(), rest.targets)
        # A drive fault stops every axis and names its cause; a fault reset clears it.
        fakes.inject_fault(2, FaultKind.EMCY_FAULT)
        assert wait_until(lambda: system.faulted, WAIT_S)
        assert wait_until(lambda: State.OPERATION_ENABLED.value not in states(system), WAIT_S)
        causes = [a.fault_cause for a in system.status().axes]
        assert causes == [FaultCause.STOPPED, FaultCause.DRIVE_FAULT, FaultCause.STOPPED]
        assert wait_until(lambda: State.QUICK_STOP_ACTIVE.value not in states(system), WAIT_S)
        system.reset_fault()
        assert states(system) == [State.SWITCHED_ON.value] * 3 and not system.faulted
        system.enable()
        assert states(system) == [State.OPERATION_ENABLED.value] * 3
        system.disable()
        assert states(system) == [State.SWITCHED_ON.value] * 3
        assert not system.faulted, system.faults()


def without_csp(path: pathlib.Path, directory: pathlib.Path) -> pathlib.Path:
    """Write the vendor's file with bit 7 (mode 8, CSP) of 0x6502 cleared; return its path."""
    text = path.read_text(encoding='latin-1')
    section = re.search(r'^\[6502\][^\[]*', text, re.MULTILINE)
    assert section is not None, f'{path}: no 0x6502'

    def cleared(match: re.Match) -> str:
        return f'{match[1]}=0x{int(match[2], 0) & ~0x80:X}'

    changed = re.sub(r'^(DefaultValue|ParameterValue|LowLimit|HighLimit)=(\S+)', cleared,
                     section[0], flags=re.MULTILINE)
    variant = directory / f'no_csp{path.suffix}'
    variant.write_text(text[:section.start()] + changed + text[section.end():],
                       encoding='latin-1')
    return variant


@pytest.mark.parametrize('name', vendor_files())
def test_drive_without_csp_is_refused_naming_0x6502(
        name: str, channel: str, tmp_path: pathlib.Path) -> None:
    """0x6502 without mode 8: the config is refused in one line; the fake refuses 0x6060 = 8."""
    variant = without_csp(vendor_file(name), tmp_path)
    with pytest.raises(ServoConfigError) as refused:
        vendor_config(name, variant, channel)
    message = str(refused.value)
    assert '\n' not in message and '0x6502' in message and '0x6060' in message
    with FakeDriveSet(channel, [1], drive_file=str(variant)) as fakes:
        assert fakes.wait_booted(2.0)
        assert 8 not in fakes.profile.supported_modes
        with pytest.raises(SdoAbortedError) as aborted:
            fakes[1].objects.take_write(0x6060, 0, 8, 0.0)
        assert aborted.value.code == 0x06090030
