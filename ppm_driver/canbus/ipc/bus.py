"""``ppm_ipc``: a CAN bus between the processes of this machine (python-can interface).

For the simulation and the benchmarks where no kernel CAN exists (``vcan`` needs AF_CAN):
every process that opens ``can.Bus(interface='ppm_ipc', channel=NAME)`` joins the bus
``NAME``; a frame one endpoint sends reaches every other endpoint of that channel, never the
sender itself (as on SocketCAN), in the order it was sent.

How: each endpoint listens on a Unix ``SOCK_SEQPACKET`` socket in the channel's directory
(``<tmp>/ppm-can-<uid>/<channel>/``, mode 0700: no port, nothing reachable from another
machine or user) and is connected to every other endpoint (a full mesh; a newcomer connects to
the endpoints already there, under the channel's lock file).  A frame costs one ``send`` per
peer and one ``recv`` at each; sending never blocks (a peer whose buffer is full loses the
frame, counted in :attr:`IpcBus.dropped`, as a CAN controller whose receive buffer overflows).
Datagram sockets would be simpler but the kernel queues only ``net.unix.max_dgram_qlen`` (10)
of them per receiver.  Endpoints die with their process (the kernel closes the sockets); the
socket file a killed process leaves behind is removed by the next endpoint that finds it dead.

Timestamps: a frame carries the time [s, ``time.time()``] its sender put into the message, or,
when that is 0 (python-can's default), the time it was sent: one clock for every process.

``receive=False`` opens a send-only endpoint (the SYNC cycle process): the others do not send
it their frames.  Not a model of the bus's timing: frames take no wire time and never collide.
"""

import collections
import errno
import fcntl
import itertools
import os
import pathlib
import re
import select
import socket
import struct
import tempfile
import threading
import time
from typing import Deque, List, Optional, Tuple

import can

#: The python-can interface name (setup.py registers it in the ``can.interface`` group).
INTERFACE = 'ppm_ipc'
#: A frame: timestamp [s], CAN ID, DLC, flags, 8 data bytes.
FRAME = struct.Struct('<dIBB8s')
#: First packet on a new connection: magic and whether the connecting endpoint receives.
HELLO = struct.Struct('<4s?')
HELLO_MAGIC = b'PPMc'
FLAG_EXTENDED, FLAG_REMOTE, FLAG_ERROR = 0x01, 0x02, 0x04
#: Channel names: letters, digits, ``_ . -``; short enough for a Unix socket path.
CHANNEL_PATTERN = re.compile(r'[A-Za-z0-9_.\-]{1,64}')
#: Socket buffer of each connection [bytes]: several hundred frames.
SOCKET_BUFFER_BYTES = 1 << 20
#: Pending connections a listening endpoint keeps.
LISTEN_BACKLOG = 64
#: Another channel's directory whose endpoints are all dead is removed once this old [s].
STALE_CHANNEL_AGE_S = 60.0
LOCK_NAME = '.lock'

_ENDPOINT_NUMBERS = itertools.count()
_GONE = (BrokenPipeError, ConnectionResetError, ConnectionRefusedError, FileNotFoundError)


def base_directory() -> pathlib.Path:
    """Return the directory holding every channel of this user (``PPM_CAN_IPC_DIR`` or tmp)."""
    override = os.environ.get('PPM_CAN_IPC_DIR')
    return pathlib.Path(override) if override else \
        pathlib.Path(tempfile.gettempdir()) / f'ppm-can-{os.getuid()}'


def channel_directory(channel: str) -> pathlib.Path:
    """Return the directory of ``channel``; CanInitializationError for a bad name."""
    if not isinstance(channel, str) or not CHANNEL_PATTERN.fullmatch(channel):
        raise can.CanInitializationError(
            f'ppm_ipc channel {channel!r}: use 1..64 letters, digits, "_", "." or "-"')
    return base_directory() / channel


def encode(msg: can.Message, now: float) -> bytes:
    """Return the packet of ``msg`` (its own timestamp, or ``now`` when it has none)."""
    flags = (FLAG_EXTENDED if msg.is_extended_id else 0) | \
        (FLAG_REMOTE if msg.is_remote_frame else 0) | (FLAG_ERROR if msg.is_error_frame else 0)
    return FRAME.pack(msg.timestamp or now, msg.arbitration_id, msg.dlc, flags,
                      bytes(msg.data[:8]))


def decode(packet: bytes, channel: str) -> can.Message:
    """Return the message of a frame packet."""
    timestamp, can_id, dlc, flags, data = FRAME.unpack(packet)
    return can.Message(timestamp=timestamp, arbitration_id=can_id,
                       is_extended_id=bool(flags & FLAG_EXTENDED),
                       is_remote_frame=bool(flags & FLAG_REMOTE),
                       is_error_frame=bool(flags & FLAG_ERROR), dlc=dlc,
                       data=data[:min(dlc, 8)], channel=channel, is_rx=True)


class _Peer:
    """A connection to another endpoint; ``receives``: whether it wants our frames."""

    __slots__ = ('sock', 'receives', 'greeted')

    def __init__(self, sock: socket.socket, receives: bool, greeted: bool) -> None:
        self.sock = sock
        self.receives = receives
        self.greeted = greeted


class _ChannelLock:
    """The channel directory's lock file, held while an endpoint joins or leaves."""

    def __init__(self, directory: pathlib.Path) -> None:
        self._directory = directory
        self._fd = -1

    def __enter__(self) -> '_ChannelLock':
        while True:
            _make_private_directory(self._directory.parent)
            self._directory.mkdir(mode=0o700, exist_ok=True)
            path = self._directory / LOCK_NAME
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
            fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                if os.fstat(fd).st_ino == os.stat(path).st_ino:
                    self._fd = fd
                    return self
            except FileNotFoundError:
                pass
            os.close(fd)          # the directory was removed meanwhile: take the new one

    def __exit__(self, *exc_info: object) -> None:
        os.close(self._fd)


class IpcBus(can.BusABC):
    """One endpoint of a ``ppm_ipc`` channel (see the module docstring).

    :param channel: the channel's name (1..64 letters, digits, ``_ . -``).
    :param receive: False for a send-only endpoint (the others do not send it frames).
    :param can_filters: python-can filters, applied to received frames.
    """

    def __init__(self, channel: str, receive: bool = True,
                 can_filters: Optional[can.typechecking.CanFilters] = None,
                 **kwargs: object) -> None:
        self._directory = channel_directory(channel)
        self.channel_info = f'ppm_ipc channel {channel} ({self._directory})'
        self._channel = channel
        self._receive = bool(receive)
        self._lock = threading.Lock()
        self._peers: Tuple[_Peer, ...] = ()
        self._pending: Deque[can.Message] = collections.deque()
        self.dropped = 0
        self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            _sweep_dead_channels(self._directory)
            with _ChannelLock(self._directory):
                role = 'rx' if self._receive else 'tx'
                self._path = self._directory / f'{os.getpid()}-{next(_ENDPOINT_NUMBERS)}-{role}'
                self._listener.bind(str(self._path))
                self._listener.listen(LISTEN_BACKLOG)
                self._listener.setblocking(False)
                peers = [self._connect(path) for path in sorted(self._directory.iterdir())
                         if path != self._path and path.name != LOCK_NAME]
                self._peers = tuple(peer for peer in peers if peer is not None)
        except OSError as exc:
            self._listener.close()
            raise can.CanInitializationError(
                f'cannot open ppm_ipc channel {channel} in {self._directory}: {exc}') from exc
        super().__init__(channel, can_filters=can_filters, **kwargs)

    # ------------------------------------------------------------------------------------
    # Joining and leaving

    def _connect(self, path: pathlib.Path) -> Optional[_Peer]:
        """Connect to the endpoint listening at ``path``; remove it if it is dead."""
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            sock.connect(str(path))
            _tune(sock)
            sock.send(HELLO.pack(HELLO_MAGIC, self._receive))
        except _GONE:
            sock.close()
            _unlink(path)            # a socket file its dead process left behind
            return None
        except OSError:
            sock.close()
            return None
        return _Peer(sock, receives=path.name.endswith('-rx'), greeted=True)

    def _accept(self) -> None:
        """Take new connections and their greetings (called with the lock held)."""
        peers = list(self._peers)
        while True:
            try:
                sock, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            _tune(sock)
            peers.append(_Peer(sock, receives=False, greeted=False))
        for peer in peers:
            if not peer.greeted:
                self._read_greeting(peer)
        self._peers = tuple(peer for peer in peers if peer.sock.fileno() >= 0)

    @staticmethod
    def _read_greeting(peer: _Peer) -> None:
        try:
            packet = peer.sock.recv(64, socket.MSG_DONTWAIT)
        except BlockingIOError:
            return                   # not there yet: asked again next time
        except OSError:
            packet = b''
        if len(packet) == HELLO.size and packet[:4] == HELLO_MAGIC:
            peer.receives = HELLO.unpack(packet)[1]
            peer.greeted = True
        else:
            peer.sock.close()        # not one of ours, or gone before it said hello

    def _drop(self, peer: _Peer) -> None:
        with self._lock:
            self._peers = tuple(p for p in self._peers if p is not peer)
        peer.sock.close()

    def shutdown(self) -> None:
        """Leave the channel: close every connection, remove the socket file."""
        if self._is_shutdown:
            return
        super().shutdown()
        with self._lock:
            peers, self._peers = self._peers, ()
        for peer in peers:
            peer.sock.close()
        self._listener.close()
        try:
            with _ChannelLock(self._directory):
                _unlink(self._path)
                _remove_if_empty(self._directory)
        except OSError:
            pass

    # ------------------------------------------------------------------------------------
    # Frames

    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        """Send ``msg`` to every other endpoint of the channel (never blocks)."""
        if self._is_shutdown:
            raise can.CanOperationError('ppm_ipc bus is shut down')
        with self._lock:             # newcomers, also while no thread receives here
            self._accept()
        packet = encode(msg, time.time())
        for peer in self._peers:
            if not peer.receives:
                continue
            try:
                peer.sock.send(packet, socket.MSG_DONTWAIT)
            except BlockingIOError:
                self.dropped += 1    # that endpoint does not read: it loses the frame
            except OSError as exc:
                if isinstance(exc, _GONE) or exc.errno in (errno.EPIPE, errno.ECONNRESET):
                    self._drop(peer)
                else:
                    raise can.CanOperationError(f'ppm_ipc send failed: {exc}') from exc

    def _recv_internal(self, timeout: Optional[float]) -> Tuple[Optional[can.Message], bool]:
        if self._pending:
            return self._pending.popleft(), False
        deadline = None if timeout is None else time.monotonic() + timeout
        accept = True
        while not self._is_shutdown:
            if accept:
                with self._lock:
                    self._accept()
            peers = {peer.sock: peer for peer in self._peers}
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                ready, _, _ = select.select([self._listener, *peers], [], [], remaining)
            except (ValueError, OSError):   # a socket closed meanwhile: look again
                ready = []
            accept = self._listener in ready
            for sock in ready:
                peer = peers.get(sock)
                if peer is None:
                    continue
                if peer.greeted:
                    self._read_frames(peer)
                else:
                    accept = True            # its greeting is read by _accept
            if self._pending:
                return self._pending.popleft(), False
            if deadline is not None and time.monotonic() >= deadline:
                break
        return None, False

    def _read_frames(self, peer: _Peer) -> None:
        """Read every frame waiting on one connection."""
        while True:
            try:
                packet = peer.sock.recv(64, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                packet = b''
            if not packet:           # the other endpoint left
                self._drop(peer)
                return
            if len(packet) == FRAME.size:
                self._pending.append(decode(packet, self._channel))


def _tune(sock: socket.socket) -> None:
    for option in (socket.SO_SNDBUF, socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, SOCKET_BUFFER_BYTES)
        except OSError:
            pass


def _make_private_directory(path: pathlib.Path) -> None:
    """Create ``path`` (mode 0700); OSError unless it is this user's and private."""
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    info = path.stat()
    if info.st_uid != os.getuid() or info.st_mode & 0o077:
        raise PermissionError(f'{path} must belong to this user with mode 0700 (it has '
                              f'owner {info.st_uid}, mode {info.st_mode & 0o777:o})')


def _unlink(path: pathlib.Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass


def _remove_if_empty(directory: pathlib.Path) -> None:
    """Remove a channel directory that has only its lock file left (lock held)."""
    entries = [path for path in directory.iterdir() if path.name != LOCK_NAME]
    if not entries:
        _unlink(directory / LOCK_NAME)
        try:
            directory.rmdir()
        except OSError:
            pass


def _sweep_dead_channels(keep: pathlib.Path) -> None:
    """Remove old channel directories whose endpoints are all dead (killed processes)."""
    base = keep.parent
    try:
        candidates = [path for path in base.iterdir() if path.is_dir() and path != keep]
    except FileNotFoundError:
        return
    now = time.time()
    for directory in candidates:
        try:
            if now - directory.stat().st_mtime < STALE_CHANNEL_AGE_S:
                continue
            with _ChannelLock(directory):
                sockets = [p for p in directory.iterdir() if p.name != LOCK_NAME]
                if all(not _alive(path) for path in sockets):
                    for path in sockets:
                        _unlink(path)
                    _remove_if_empty(directory)
        except OSError:
            continue


def _alive(path: pathlib.Path) -> bool:
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        probe.connect(str(path))
        return True
    except OSError:
        return False
    finally:
        probe.close()


def list_peers(channel: str) -> List[str]:
    """Return the endpoint names of ``channel`` (for diagnostics and tests)."""
    directory = channel_directory(channel)
    try:
        return sorted(path.name for path in directory.iterdir() if path.name != LOCK_NAME)
    except FileNotFoundError:
        return []
