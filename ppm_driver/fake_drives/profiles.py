"""Drive profiles: how strictly a fake drive behaves, each modelled on documented behaviour.

A master that has only met a forgiving simulation shares its misunderstandings.  These
profiles make the fake behave as commercial CiA 402 drives are documented to behave; the
master's tests run against every one of them.

* ``strict`` (the default): what CiA 301 and CiA 402 allow a conformant drive to do, all at
  once.  It boots with valid factory PDOs (RPDO1 = controlword, TPDO1 = statusword, the
  predefined connection set, the TPDO COB-ID allowing remote requests as the factory values
  of Copley's, Elmo's and Faulhaber's files do) and refuses PDO mapping writes while a PDO is
  valid (abort 0x08000022), a COB-ID change while it is valid (0x06090030) and any PDO
  configuration in NMT operational (0x08000022), following CiA 301's PDO mapping procedure;
  it aborts modes of operation it does not support (0x06090030, CiA 402 leaves the supported
  set to the device: 0x6502) and shows a new mode in 0x6061 only some time later; switching
  on, enabling and fault reset take 20 to 100 ms (drives check their power stage and release
  brakes); statusword bit 12 ("drive follows the target") comes some SYNC cycles after
  OPERATION ENABLED; SDO answers come 2 to 8 ms late; it answers no SDO in NMT STOPPED
  (CiA 301: only NMT and heartbeat there; also documented e.g. in Faulhaber's MC 5004
  CANopen manual, "SDO and PDO are switched off"); QUICK STOP ACTIVE lasts at least two
  cycles, so that it shows in a TPDO; its TPDO answers the SYNC with the values sampled
  before the latest RPDO is applied (one cycle of transport lag).  A drive without remote
  request support may refuse a TPDO COB-ID that allows them (CiA 301, 0x06090030):
  ``tpdo_rtr_refused`` models that; no profile sets it, since the vendors' files allow them.
* ``rpm_units``: ``strict``, plus velocities in motor revolutions per minute and accelerations
  in rpm/s (4096 counts per revolution), 0x60A9 = 0x00B44700 (rpm), and the interpolation time
  index 0x60C2:02 fixed at -3 (read-only).  Modelled on Nanotec's manuals (PD6-C: "60A9h SI
  Unit Velocity, preset value 00B44700h"; PD4-E: 60C2h:02h "must have the value -3") and on
  drives whose firmware scales 0x60A9 only by its prefix (Synapticon SOMANET: 1, 0.1, 0.01,
  0.001 rpm).  Other drives in rpm differ: maxon's EPOS4 file has 0x60C2:02 writable.
* ``minimal_objects``: ``strict`` without the optional objects real drives' files lack:
  home offset 0x607C and SI unit velocity 0x60A9 (EPOS4 has no 0x607C; Copley, Elmo and
  Faulhaber no 0x60A9), max profile velocity 0x607F, interpolation time period 0x60C2 and
  error code 0x603F (the last two absent on Faulhaber's MC 5004); SDO abort 0x06020000,
  object does not exist.
  Real drives also lack the consumer heartbeat time 0x1016 (Copley's Accelnet), but such a
  drive has node guarding 0x100C/0x100D instead, which the shipped dictionary does not
  describe: a fake without 0x1016 is built from a file that has guarding (Copley's, with
  ``--drive-file``), so this profile keeps 0x1016.
* ``self_starting``: ``strict``, and it enters NMT OPERATIONAL by itself right after its
  boot-up message, as a device configured as self-starting does (CiA 302's NMT start-up
  behaviour; many drives offer it as an "auto start" option).  A master must send NMT enter
  pre-operational before it configures such a drive.
* ``permissive``: forgiving where real drives are not: instant state changes and SDO
  answers, every object, mapping accepted in any state, unsupported modes taken as "no mode",
  no transport lag.  For experiments only; it is not what a drive does.

A fake built from a vendor's EDS/DCF file (:mod:`ppm_driver.fake_drives.drive_file`) takes
one of these profiles for its behaviour and the file for its objects: ``file_dictionary`` is
then set, and the file decides which objects exist, their access and limits.
"""

import dataclasses
from dataclasses import dataclass, field
from typing import Dict, FrozenSet, Mapping, Optional, Tuple, Union

from ppm_driver.fake_drives.errors import FakeDriveConfigError

#: Encoder counts per motor revolution of the profiles with revolution units.
COUNTS_PER_REVOLUTION = 4096
#: 0x60A9 value of revolutions per minute (CiA 402 / CiA 303-2 SI unit coding).
SI_UNIT_RPM = 0x00B44700


@dataclass(frozen=True)
class DriveProfile:
    """How a fake drive behaves (see the module docstring for the documented models)."""

    name: str
    summary: str
    # CiA 402 state machine.
    state_delay_s: Tuple[float, float] = (0.0, 0.0)   # switching on, enabling, fault reset
    follow_delay_cycles: int = 0        # statusword bit 12 this many SYNCs after enable
    quick_stop_min_cycles: int = 0      # QUICK STOP ACTIVE lasts at least this many SYNCs
    transport_lag: bool = False         # TPDO sampled before the RPDO is applied
    # Modes.
    supported_modes: Optional[FrozenSet[int]] = None  # None: any value (unknown = no mode)
    mode_display_delay_s: float = 0.0   # 0x6061 shows a new mode this much later
    homing_methods: FrozenSet[int] = frozenset({17, 18, 35, 37})
    refuse_unsupported_homing: bool = False   # 0x6098 abort, else a homing error at start
    # Communication (CiA 301).
    sdo_delay_s: Tuple[float, float] = (0.0, 0.0)
    sdo_in_stopped: bool = True
    factory_pdos: bool = False          # valid factory RPDO1/TPDO1 at boot
    strict_pdo_rules: bool = False      # PDO configuration only as CiA 301 allows it
    tpdo_rtr_refused: bool = False      # TPDO COB-ID with bit 30 = 0 aborts (no RTR support)
    self_starting: bool = False         # NMT OPERATIONAL right after boot-up
    # Objects.
    absent_objects: FrozenSet[int] = frozenset()
    read_only_values: Mapping[Tuple[int, int], int] = field(default_factory=dict)
    file_dictionary: bool = False       # objects, access and limits are a vendor file's
    # Units of velocities and accelerations: revolutions per minute (and rpm/s), or counts/s
    # and counts/s^2 times a power of ten (Copley: 0.1 counts/s and 10 counts/s^2).
    velocity_in_rpm: bool = False
    counts_per_revolution: int = COUNTS_PER_REVOLUTION
    si_unit_velocity: Optional[int] = None    # 0x60A9; None: the object does not exist
    velocity_unit_counts: float = 1.0         # counts/s in one velocity unit (not rpm)
    acceleration_unit_counts: float = 1.0     # counts/s^2 in one acceleration unit (not rpm)

    @property
    def counts_per_velocity_unit(self) -> float:
        """Counts/s in one unit of the drive's velocities (0x606C, 0x607F, 0x6099)."""
        if self.velocity_in_rpm:
            return self.counts_per_revolution / 60.0
        return self.velocity_unit_counts

    @property
    def counts_per_acceleration_unit(self) -> float:
        """Counts/s^2 in one unit of the drive's accelerations (0x6085, 0x609A, 0x60C5)."""
        if self.velocity_in_rpm:
            return self.counts_per_revolution / 60.0
        return self.acceleration_unit_counts

    def servo_axis_keys(self) -> Dict[str, object]:
        """Return the servo.yaml axis keys a master needs for this drive's units."""
        if self.velocity_in_rpm:
            return {'velocity_unit': 'rpm', 'acceleration_unit': 'rpm/s',
                    'counts_per_revolution': self.counts_per_revolution}
        if (self.velocity_unit_counts, self.acceleration_unit_counts) == (1.0, 1.0):
            return {}
        return {'velocity_unit': f'{self.velocity_unit_counts:g} counts/s',
                'acceleration_unit': f'{self.acceleration_unit_counts:g} counts/s^2'}


PERMISSIVE = DriveProfile(
    name='permissive',
    summary='forgiving: instant, every object, any state (not a real drive)')

STRICT = DriveProfile(
    name='strict',
    summary='what CiA 301/402 allow a drive to do: slow states and SDOs, valid factory PDOs, '
            'mapping only by the procedure in pre-operational, one cycle of transport lag',
    state_delay_s=(0.02, 0.1), follow_delay_cycles=3, quick_stop_min_cycles=2,
    transport_lag=True, supported_modes=frozenset({1, 3, 6, 8}), mode_display_delay_s=0.02,
    refuse_unsupported_homing=True, sdo_delay_s=(0.002, 0.008), sdo_in_stopped=False,
    factory_pdos=True, strict_pdo_rules=True)

RPM_UNITS = dataclasses.replace(
    STRICT, name='rpm_units',
    summary='strict, velocities in rpm and accelerations in rpm/s (0x60A9 = 0x00B44700), '
            '0x60C2:02 read-only at -3 (Nanotec-like; EPOS4 has it writable)',
    velocity_in_rpm=True, si_unit_velocity=SI_UNIT_RPM,
    read_only_values={(0x60C2, 2): -3})

#: Optional objects that real drives' files lack (see the module docstring for which drive).
OBJECTS_REAL_DRIVES_LACK = frozenset({0x607C, 0x607F, 0x60C2, 0x603F, 0x1016, 0x60A9})
#: Those a drive can lack while its dictionary is the shipped one (0x1016 needs guarding).
MINIMAL_ABSENT_OBJECTS = OBJECTS_REAL_DRIVES_LACK - {0x1016}

MINIMAL_OBJECTS = dataclasses.replace(
    STRICT, name='minimal_objects',
    summary='strict, without the optional objects real drives lack: 0x607C home offset, '
            '0x607F max profile velocity, 0x60C2 interpolation period, 0x603F error code, '
            '0x60A9 SI unit velocity',
    absent_objects=MINIMAL_ABSENT_OBJECTS)

SELF_STARTING = dataclasses.replace(
    STRICT, name='self_starting',
    summary='strict, and NMT OPERATIONAL by itself right after boot-up', self_starting=True)

#: The profiles by name.
PROFILES: Dict[str, DriveProfile] = {profile.name: profile for profile in (
    STRICT, RPM_UNITS, MINIMAL_OBJECTS, SELF_STARTING, PERMISSIVE)}
#: The profile a fake drive has unless told otherwise.
DEFAULT_PROFILE = 'strict'


def get_profile(profile: Union[str, DriveProfile, None]) -> DriveProfile:
    """Return a profile by name (or as given); FakeDriveConfigError naming the known ones."""
    if profile is None:
        return PROFILES[DEFAULT_PROFILE]
    if isinstance(profile, DriveProfile):
        return profile
    try:
        return PROFILES[profile]
    except KeyError:
        raise FakeDriveConfigError(f'unknown drive profile {profile!r}; profiles: '
                                   f'{", ".join(PROFILES)}') from None
