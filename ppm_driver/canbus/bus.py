"""Opening a python-can bus, with a message that says how to bring a missing one up."""

from typing import Dict, Optional

import can

from ppm_driver.canbus.errors import BusOpenError

#: Interfaces without a bitrate argument (socketcan: it is set with ``ip link``).
INTERFACES_WITHOUT_BITRATE = ('socketcan', 'virtual')
#: What python-can raises when an interface or channel cannot be opened.
OPEN_ERRORS = (can.CanError, OSError, ValueError, ImportError, NotImplementedError)


def open_bus(interface: str, channel: str, bitrate: Optional[int] = None,
             receive: bool = True) -> can.BusABC:
    """Open a python-can bus.

    :param interface: python-can interface, e.g. ``'socketcan'``, ``'ppm_ipc'``, ``'pcan'``.
    :param channel: its channel, e.g. ``'can0'``.
    :param bitrate: bit rate [bit/s] for interfaces that take one (not ``socketcan`` or
        ``virtual``); None leaves the interface's default.
    :param receive: False for a send-only bus: ``ppm_ipc`` peers then send it no frames,
        other interfaces get an empty filter list (on socketcan a kernel filter: nothing is
        queued for it).
    :raises BusOpenError: on any failure, with the reason and, for socketcan, the command
        that brings the channel up.
    """
    kwargs: Dict[str, object] = {'interface': interface, 'channel': channel}
    if bitrate is not None and interface not in INTERFACES_WITHOUT_BITRATE:
        kwargs['bitrate'] = bitrate
    if not receive:
        if interface == 'ppm_ipc':
            kwargs['receive'] = False
        else:
            kwargs['can_filters'] = []
    try:
        return can.Bus(**kwargs)
    except OPEN_ERRORS as exc:
        hint = bring_up_hint(interface, channel, bitrate)
        raise BusOpenError(f'cannot open CAN bus {interface}/{channel}: {exc}{hint}',
                           interface, channel, str(exc), hint) from exc


def bring_up_hint(interface: str, channel: str, bitrate: Optional[int] = None) -> str:
    """Return how to bring a socketcan channel up (``' (...)'``), or ``''`` for others."""
    if interface != 'socketcan':
        return ''
    if channel.startswith('vcan'):
        return (f' (create it: `modprobe vcan; ip link add {channel} type vcan; '
                f'ip link set {channel} up`)')
    return (f' (is it up?  `ip link set {channel} up type can bitrate '
            f'{bitrate or "<bit/s>"}`)')
