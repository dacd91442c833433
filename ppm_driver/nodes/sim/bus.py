"""The simulation's CAN bus: a free vcan interface this process claims, else ppm_ipc.

The fake drives and the driver run in different processes, so the bus must cross processes: a
SocketCAN ``vcan`` interface where the kernel has one that is up (claimed with a lock file, so
two simulations never share it), else the ``ppm_ipc`` bus of :mod:`ppm_driver.canbus.ipc.bus`
on a channel of this process alone (``ppm_sim_<namespace>_<pid>``). ``PPM_SIM_BUS=ppm_ipc``
keeps the simulation off the vcan interfaces that exist. No ROS here.
"""

import fcntl
import os
import pathlib
import re
import socket
import tempfile
from typing import Any, Dict, List, Optional, Tuple

from ppm_driver import servo

#: python-can interface of the simulation where no vcan interface is free.
IPC_INTERFACE = 'ppm_ipc'
#: Set to ``ppm_ipc`` to keep the simulation off vcan interfaces that exist.
BUS_ENVIRONMENT = 'PPM_SIM_BUS'
#: Linux ARPHRD_CAN: the type of a CAN network interface in /sys/class/net/<name>/type.
ARPHRD_CAN = 280

#: vcan interfaces this process has claimed (name -> open lock file descriptor).
_CLAIMED: Dict[str, int] = {}


def simulation_config(config: 'servo.ServoConfig', values: Dict[str, Any],
                      namespace: str) -> 'servo.ServoConfig':
    """Return ``config`` on the simulation's bus (bus.* parameters, a free vcan, or ppm_ipc)."""
    interface, channel = values['bus.interface'], values['bus.channel']
    if not interface:
        interface, channel = simulation_bus(namespace, channel)
    elif not channel:
        channel = ipc_channel(namespace) if interface == IPC_INTERFACE else config.channel
    return config.with_bus(interface, channel)


def ipc_channel(namespace: str) -> str:
    """Return the ppm_ipc channel of this process's simulation in ``namespace``."""
    slug = re.sub(r'[^A-Za-z0-9_]', '_', namespace.strip('/')) or 'root'
    return f'ppm_sim_{slug[:40]}_{os.getpid()}'


def simulation_bus(namespace: str, channel: str = '') -> Tuple[str, str]:
    """Return (interface, channel): a vcan interface this process claims, else ppm_ipc."""
    if os.environ.get(BUS_ENVIRONMENT, '') != IPC_INTERFACE:
        for name in vcan_interfaces():
            if (not channel or name == channel) and claim_vcan(name):
                return 'socketcan', name
    return IPC_INTERFACE, channel or ipc_channel(namespace)


def vcan_interfaces(sys_net: pathlib.Path = pathlib.Path('/sys/class/net')) -> List[str]:
    """Return the names of the vcan interfaces of this host that are up, if AF_CAN works."""
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (AttributeError, OSError):
        return []                        # no kernel CAN (a container, another OS)
    names = []
    for path in sorted(sys_net.glob('vcan*')):
        try:
            is_can = int((path / 'type').read_text()) == ARPHRD_CAN
            up = int((path / 'flags').read_text(), 16) & 0x1
        except (OSError, ValueError):
            continue
        if is_can and up:
            names.append(path.name)
    return names


def claim_vcan(name: str, lock_dir: Optional[pathlib.Path] = None) -> bool:
    """Claim vcan interface ``name`` for this process (a lock file); False if taken."""
    if name in _CLAIMED:
        return False
    path = (lock_dir or pathlib.Path(tempfile.gettempdir())) / \
        f'ppm-sim-{os.getuid()}-{name}.lock'
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return False
    _CLAIMED[name] = fd
    return True


def release_vcan(name: str) -> None:
    """Give a claimed vcan interface back (no-op if this process does not hold it)."""
    fd = _CLAIMED.pop(name, None)
    if fd is not None:
        os.close(fd)
