"""The exception of the device-file layer: a drive's EDS/DCF that cannot be read or loaded."""

import pathlib
from typing import Optional, Union


class DeviceFileError(ValueError):
    """An EDS/DCF file cannot be read or loaded.

    The message is one line: ``'<path>:<line>: <reason>'`` (``'<path>: <reason>'`` when no
    line is to blame, e.g. a missing file).

    :param path: the file.
    :param line: the 1-based line at fault, None when no line is.
    :param reason: what is wrong, in words.
    """

    def __init__(self, path: Union[str, pathlib.Path], line: Optional[int],
                 reason: str) -> None:
        self.path = str(path)
        self.line = line
        self.reason = ' '.join(reason.split())
        where = self.path if line is None else f'{self.path}:{line}'
        super().__init__(f'{where}: {self.reason}')
