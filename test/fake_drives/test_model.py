"""The fake drive's model without a bus: state delays, mode display, bit 12, quick stop, units.

Time is passed explicitly, so the profiles' delays are checked exactly, not by the clock.
"""

import dataclasses

import canopen
import pytest

from ppm_driver.config_paths import find_config
from ppm_driver.fake_drives import PROFILES
from ppm_driver.fake_drives.dictionary import model_defaults
from ppm_driver.fake_drives.model import DriveModel
from ppm_driver.fake_drives.profiles import DriveProfile
from ppm_driver.cia402.profile import Command, ControlBit, OperationMode, State, StatusBit

OD = canopen.objectdictionary.import_od(str(find_config('ppm_fake_drive.eds')), 1)
CYCLE_S = 0.002


def model(profile: DriveProfile, position: int = 0) -> DriveModel:
    """Return a booted drive model of ``profile``, in SWITCH ON DISABLED."""
    drive = DriveModel(profile, model_defaults(OD, profile), position,
                       (-1_000_000, 1_000_000), -990_000, seed=1)
    drive.boot()
    return drive


def enable(drive: DriveModel, now: float = 0.0) -> float:
    """Walk a model to OPERATION ENABLED in mode 8, waiting out its delays; return the time."""
    drive.set_mode(int(OperationMode.CYCLIC_SYNCHRONOUS_POSITION), now)
    for command in (Command.SHUTDOWN, Command.SWITCH_ON, Command.ENABLE_OPERATION):
        drive.apply_controlword(command.controlword, now)
        now += 0.2
        drive.tick(now)
    assert drive.state is State.OPERATION_ENABLED
    return now


def test_strict_state_changes_take_20_to_100_ms() -> None:
    """A commanded transition completes within the profile's delay, not before."""
    drive = model(PROFILES['strict'])
    drive.apply_controlword(Command.SHUTDOWN.controlword, now=10.0)
    drive.tick(10.019)
    assert drive.state is State.SWITCH_ON_DISABLED
    drive.tick(10.1001)
    assert drive.state is State.READY_TO_SWITCH_ON


def test_quick_stop_and_disable_voltage_are_immediate() -> None:
    """Safety reactions do not wait: quick stop acts at once even on a strict drive."""
    drive = model(PROFILES['strict'])
    now = enable(drive)
    drive.apply_controlword(Command.QUICK_STOP.controlword, now)
    assert drive.state is State.QUICK_STOP_ACTIVE


def test_permissive_state_changes_are_instant() -> None:
    """The permissive profile switches at once."""
    drive = model(PROFILES['permissive'])
    drive.apply_controlword(Command.SHUTDOWN.controlword, now=0.0)
    assert drive.state is State.READY_TO_SWITCH_ON


def test_mode_display_shows_the_mode_late_and_unsupported_modes_refused() -> None:
    """0x6061 follows 0x6060 after the delay; a mode the drive lacks is refused."""
    drive = model(PROFILES['strict'])
    with pytest.raises(ValueError):
        drive.set_mode(7, now=0.0)                       # interpolated position: not supported
    drive.set_mode(8, now=0.0)
    drive.tick(0.019)
    assert drive.mode is OperationMode.NO_MODE
    drive.tick(0.021)
    assert drive.mode is OperationMode.CYCLIC_SYNCHRONOUS_POSITION
    permissive = model(PROFILES['permissive'])
    permissive.set_mode(7, now=0.0)                      # taken as "no mode", no abort
    assert permissive.mode is OperationMode.NO_MODE


def test_bit_12_comes_cycles_after_enable_and_targets_wait_for_it() -> None:
    """Statusword bit 12 ("follows the target") after 3 SYNC cycles; until then it holds."""
    drive = model(PROFILES['strict'])
    enable(drive)
    drive.target = 5000
    seen = []
    for _ in range(5):
        seen.append(bool(drive.statusword() & StatusBit.CSP_DRIVE_FOLLOWS_TARGET))
        drive.step(CYCLE_S)
    assert seen == [False, False, False, True, True]
    assert drive.target == 5000 and drive.position_actual() > 0


def test_quick_stop_active_lasts_two_cycles_when_standing() -> None:
    """Standing still, QUICK STOP ACTIVE still lasts two cycles (so a TPDO shows it)."""
    strict, permissive = model(PROFILES['strict']), model(PROFILES['permissive'])
    for drive in (strict, permissive):
        now = enable(drive)
        drive.apply_controlword(Command.QUICK_STOP.controlword, now)
        drive.step(CYCLE_S)
    assert strict.state is State.QUICK_STOP_ACTIVE
    assert permissive.state is State.SWITCH_ON_DISABLED
    strict.step(CYCLE_S)
    assert strict.state is State.SWITCH_ON_DISABLED


@pytest.mark.parametrize('option, final', [(2, State.SWITCH_ON_DISABLED),
                                           (6, State.QUICK_STOP_ACTIVE)])
def test_quick_stop_option_code(option: int, final: State) -> None:
    """0x605A = 2 ends in SWITCH ON DISABLED, 6 stays in QUICK STOP ACTIVE (CiA 402)."""
    drive = model(PROFILES['permissive'])
    now = enable(drive)
    drive.set_param(0x605A, 0, option)
    drive.velocity = 50_000.0
    drive.apply_controlword(Command.QUICK_STOP.controlword, now)
    for _ in range(200):
        drive.step(CYCLE_S)
    assert drive.state is final and drive.velocity == 0.0


def test_rpm_profile_reports_and_takes_revolutions_per_minute() -> None:
    """With rpm units, 0x606C is in rpm and 0x607F limits the slider in rpm."""
    profile = PROFILES['rpm_units']
    drive = model(profile)
    drive.velocity = 4096.0                               # one revolution per second
    assert drive.velocity_actual() == 60
    assert drive.param(0x607F) == round(1_000_000 * 60 / 4096)   # EDS default in rpm
    drive.set_param(0x607F, 0, 60)                       # limit: 60 rpm = 4096 counts/s
    drive.velocity = 0.0
    enable(drive)
    drive.target = 5_000                                 # within the following error window
    for _ in range(20):
        drive.step(CYCLE_S)
    assert drive.state is State.OPERATION_ENABLED
    assert drive.velocity == pytest.approx(4096.0)


def test_homing_on_the_current_position_gives_the_home_offset() -> None:
    """Methods 35 and 37: the position actual value becomes 0x607C, the slider stays."""
    for method in (35, 37):
        drive = model(PROFILES['strict'], position=42_000)
        drive.set_param(0x607C, 0, -7_000)
        drive.set_param(0x6098, 0, method)
        drive.set_mode(6, now=0.0)
        now = 0.1
        drive.tick(now)
        for command in (Command.SHUTDOWN, Command.SWITCH_ON, Command.ENABLE_OPERATION):
            drive.apply_controlword(command.controlword, now)
            now += 0.2
            drive.tick(now)
        drive.apply_controlword(Command.ENABLE_OPERATION.controlword | ControlBit.HOMING_START,
                                now)
        for _ in range(10):
            drive.step(CYCLE_S)
        assert drive.statusword() & StatusBit.HOMING_ATTAINED
        assert drive.position_actual() == -7_000 and drive.physical == 42_000


def test_strict_refuses_unsupported_homing_method() -> None:
    """A homing method the drive lacks is refused at the write (SDO abort in the node)."""
    with pytest.raises(ValueError):
        model(PROFILES['strict']).set_param(0x6098, 0, 1)
    model(PROFILES['permissive']).set_param(0x6098, 0, 1)   # taken; fails at homing start


def test_local_control_ignores_the_controlword_and_clears_bit_9() -> None:
    """Under local control the drive shows remote = 0 and does not follow the controlword."""
    drive = model(PROFILES['permissive'])
    drive.local_control = True
    drive.apply_controlword(Command.SHUTDOWN.controlword, now=0.0)
    assert drive.state is State.SWITCH_ON_DISABLED
    assert not drive.statusword() & StatusBit.REMOTE


def test_refused_enable_stays_switched_on() -> None:
    """With enable refused (safe torque off) transition 4 is not taken."""
    drive = model(dataclasses.replace(PROFILES['permissive'], name='test'))
    drive.refuse_enable = True
    for command in (Command.SHUTDOWN, Command.SWITCH_ON, Command.ENABLE_OPERATION):
        drive.apply_controlword(command.controlword, now=0.0)
    assert drive.state is State.SWITCHED_ON
