"""Simulated CiA 402 slider drives on a CAN bus (python-can + canopen's LocalNode).

Kept apart from the production master (as ros2_canopen keeps ``canopen_fake_slaves``): it
builds on the drive profile (:mod:`ppm_driver.cia402`), the CAN bus layer
(:mod:`ppm_driver.canbus`) and :mod:`ppm_driver.child_process`, never on
:mod:`ppm_driver.servo`, and the master never imports it.

* :class:`FakeDriveSet`: several drives on one bus (in-process, or ``ppm-fake-drive``);
* :class:`FakeDriveProcess`: ``ppm-fake-drive`` as a child process of a simulation or test;
* :class:`FakeDrive`: one drive, :class:`FaultKind` the faults it can be told to have;
* :data:`PROFILES` / :class:`DriveProfile`: how strictly the drives behave, each modelled on
  documented behaviour of real drives (:mod:`ppm_driver.fake_drives.profiles`); the default
  is :data:`DEFAULT_PROFILE` (``strict``), ``permissive`` forgives what real drives refuse;
* ``drive_file=``: drives built from a vendor's EDS/DCF file, which then decides their
  objects, access, limits, PDOs, modes and velocity unit
  (:mod:`ppm_driver.fake_drives.drive_file`).
"""

from ppm_driver.fake_drives.drive import FakeDrive
from ppm_driver.fake_drives.drive_set import FakeDriveSet
from ppm_driver.fake_drives.errors import FakeBusError, FakeDriveConfigError, FakeDriveError
from ppm_driver.fake_drives.faults import FaultKind
from ppm_driver.fake_drives.process import FakeDriveProcess
from ppm_driver.fake_drives.profiles import (DEFAULT_PROFILE, PROFILES, DriveProfile,
                                             get_profile)

__all__ = [
    'DEFAULT_PROFILE', 'DriveProfile', 'FakeBusError', 'FakeDrive', 'FakeDriveConfigError',
    'FakeDriveError', 'FakeDriveProcess', 'FakeDriveSet', 'FaultKind', 'PROFILES', 'get_profile',
]
