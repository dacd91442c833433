"""A real SocketCAN vcan0 for the tests: natively, or inside the QEMU guest of tools/vcan_vm.py.

Tests take the session fixture ``vcan`` (test/conftest.py) and mark themselves
``@pytest.mark.vcan``. The fixture's object has:

- ``mode``: ``'native'`` (this host's kernel has vcan0) or ``'qemu'`` (one guest per session);
- ``channel``: ``'vcan0'``, for python-can's ``interface='socketcan'``;
- ``shared_dir``: a writable directory at the same path for the test and for the commands;
- ``run(argv, timeout, env=None)``: run argv where vcan0 exists, in the test's cwd, with the
  test process's environment updated by env (DDS discovery kept on loopback); returns a
  ``subprocess.CompletedProcess`` with text ``stdout``/``stderr``; raises
  ``subprocess.TimeoutExpired`` after timeout seconds like ``subprocess.run``. Calls may run in
  parallel from several threads (e.g. a fake drive and the driver as two processes).

In the guest the host's / is read-only, /tmp is the guest's own, and every process is several
times slower than on the host (TCG): use it for what only real vcan shows, never for timing.
"""

import importlib.util
from pathlib import Path
import subprocess
import sys
from types import ModuleType
from typing import Optional, Protocol

TOOL_PATH = Path(__file__).resolve().parents[2] / 'tools' / 'vcan_vm.py'
_TOOL_MODULE = 'ppm_tools_vcan_vm'


def _load_tool() -> ModuleType:
    """Import tools/vcan_vm.py (a script, not a package) by its path, once."""
    if _TOOL_MODULE not in sys.modules:
        spec = importlib.util.spec_from_file_location(_TOOL_MODULE, TOOL_PATH)
        if spec is None or spec.loader is None:
            raise ImportError(f'cannot load {TOOL_PATH}')
        module = importlib.util.module_from_spec(spec)
        sys.modules[_TOOL_MODULE] = module
        spec.loader.exec_module(module)
    return sys.modules[_TOOL_MODULE]


vcan_vm = _load_tool()
CHANNEL: str = vcan_vm.CHANNEL
VcanHarnessError = vcan_vm.VcanHarnessError
VcanUnavailable = vcan_vm.VcanUnavailable
GuestError = vcan_vm.GuestError


class VcanEnvironment(Protocol):
    """What the ``vcan`` fixture yields (NativeVcan or QemuGuest of tools/vcan_vm.py)."""

    mode: str
    channel: str
    shared_dir: Path

    def run(self, argv: list[str], timeout: float,
            env: Optional[dict[str, str]] = None) -> subprocess.CompletedProcess:
        """Run argv where vcan0 exists; timeout in seconds."""

    def close(self) -> None:
        """Release the environment (stop the guest)."""


def open_vcan_environment() -> VcanEnvironment:
    """Return the native vcan0 or a booted guest; raise VcanUnavailable saying why not."""
    return vcan_vm.open_vcan()
