"""The vendors' EDS/DCF files of ``../shared/drives`` (beside the repository), for tests.

A user's clone has no ``../shared``: :func:`vendor_file` then skips the test, saying why.
"""

import pathlib

import pytest

#: Where the vendors' files are: ``shared/drives`` beside the repository.
VENDOR_DRIVES = pathlib.Path(__file__).resolve().parents[2].parent / 'shared' / 'drives'
#: maxon EPOS4 Module 50/15 (a DCF written by maxon's tools).
EPOS4 = 'maxon_epos4_50_15.dcf'
#: Copley Controls Accelnet (official EDS).
COPLEY = 'copley_canopen.eds'
#: The repository's shipped fake drive EDS.
SHIPPED_EDS = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'ppm_fake_drive.eds'


def vendor_file(name: str) -> pathlib.Path:
    """Return the path of a vendor's file; skip the test when ``../shared/drives`` lacks it."""
    path = VENDOR_DRIVES / name
    if not path.is_file():
        pytest.skip(f'{path} is absent (the vendors\' files are in ../shared/drives beside '
                    f'the repository, not in a clone)')
    return path
