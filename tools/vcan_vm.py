#!/usr/bin/env python3
"""A real vcan0 for the test suite, natively or inside a QEMU guest.

Hosts whose kernel lacks AF_CAN (this project's development and CI machines) still get a real
SocketCAN vcan0: Debian's own kernel is booted in QEMU (TCG, no network device), loads the CAN
and vcan modules, shares the host's file system read-only over 9p and runs a small stdlib agent
that executes commands in the guest, with the host's paths, interpreter and environment.

Everything comes from Debian packages: ``qemu-system-x86`` is installed by the set-up; the kernel
(``linux-image-amd64``'s current dependency) and ``busybox-static`` are fetched with
``apt-get download`` and unpacked with ``dpkg -x`` into a cache directory by ``prepare``.

Subcommands::

    vcan_vm.py prepare         fetch and unpack kernel + busybox, build the initramfs (cached)
    vcan_vm.py run -- CMD...   boot a guest, run CMD there (same cwd and environment), exit with
                               its exit code
    vcan_vm.py check           say whether native vcan, QEMU, or neither is available, and why

Environment: ``PPM_VCAN_CACHE`` overrides the cache directory (default ``.cache/vcan_vm`` in the
repository), ``PPM_VCAN_DISABLE_QEMU=1`` / ``PPM_VCAN_DISABLE_NATIVE=1`` rule a mode out.

Inside the guest the host's ``/`` is mounted read-only; ``/tmp`` shows the host's /tmp with a
guest-private writable layer (overlayfs over tmpfs); ``/run`` and ``/dev/shm`` are guest tmpfs;
the environment's ``shared_dir`` is writable and visible at the same path on the host and in
the guest. The guest has one vCPU (a second one made everything slower on the 2 shared host
cores), 1 GiB and no network device. It boots in about 10 s on an idle host (20-28 s with the
cores busy); a venv python that imports python-can takes 5-10 s there, several times the host.
"""

import argparse
import atexit
import compileall
import ctypes
import fcntl
import gzip
import hashlib
import itertools
import json
import lzma
import os
from pathlib import Path
import shutil
import signal
import socket
import stat
import struct
import subprocess
import sys
import tempfile
import threading
import time
from typing import Callable, Iterable, Optional

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CACHE_DIR = REPO_ROOT / '.cache' / 'vcan_vm'
CACHE_DIR_ENV = 'PPM_VCAN_CACHE'
DISABLE_QEMU_ENV = 'PPM_VCAN_DISABLE_QEMU'
DISABLE_NATIVE_ENV = 'PPM_VCAN_DISABLE_NATIVE'

CHANNEL = 'vcan0'
QEMU_BINARY = 'qemu-system-x86_64'
KERNEL_META_PACKAGE = 'linux-image-amd64'
BUSYBOX_PACKAGE = 'busybox-static'
# Modules the guest loads, in this order, each after the modules it depends on.
GUEST_MODULES = ('virtio_ring', 'virtio', 'virtio_pci', '9pnet_virtio', '9p', 'overlay',
                 'can', 'can_raw', 'can_dev', 'vcan')

GUEST_MEMORY_MIB = 1024
GUEST_CPUS = 1
QEMU_CPU_MODEL = 'max'
# Speculation mitigations only cost time in an emulated guest (they shortened the boot here).
GUEST_KERNEL_TUNING = ('mitigations=off', 'tsc=reliable')
NINEP_MSIZE_BYTES = 262144
BOOT_TIMEOUT_S = 180.0           # TCG boot is ~10 s alone; the 2 host cores are shared
RESULT_GRACE_S = 30.0            # host waits this long past a job's own timeout
POLL_INTERVAL_S = 0.02
QEMU_STOP_TIMEOUT_S = 5.0
IP_COMMAND_TIMEOUT_S = 10.0      # modprobe / ip link on the host (native mode)
APT_TIMEOUT_S = 600.0            # apt-cache, apt-get update/download, dpkg -x
CONSOLE_TAIL_CHARS = 3000

JOBS_SUBDIR = '.jobs'
READY_FILE = 'ready.json'
MANIFEST_FILE = 'manifest.json'
INITRAMFS_FILE = 'initramfs.cpio.gz'
KERNEL_FILE = 'vmlinux'  # uncompressed ELF, booted through PVH

AF_CAN = getattr(socket, 'AF_CAN', 29)
CAN_RAW = getattr(socket, 'CAN_RAW', 1)
PR_SET_PDEATHSIG = 1
IFF_UP = 0x1

INIT_TEMPLATE = r'''#!/bin/busybox sh
# Init of the vcan test guest (built by tools/vcan_vm.py prepare).
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
fail() { echo "ppm-vcan-init: FAILED: $*"; poweroff -f; }
for module in @MODULES@; do
    insmod "/lib/modules/$module" || fail "insmod $module"
done
ip link set lo up || fail "lo up"
ip link add dev "$ppm_channel" type vcan || fail "ip link add $ppm_channel type vcan"
ip link set "$ppm_channel" up || fail "$ppm_channel up"
mkdir -p /host
mount -t 9p -o trans=virtio,version=9p2000.L,ro,cache=loose,msize=@MSIZE@ hostroot /host \
    || fail "mount host root"
mount -t proc proc /host/proc
mount -t sysfs sysfs /host/sys
mount -o bind /dev /host/dev
mkdir -p /host/dev/shm /host/dev/pts
mount -t tmpfs -o mode=1777 shm /host/dev/shm
mount -t devpts devpts /host/dev/pts
# /tmp: the host's /tmp (a checkout or venv may live there) under a writable guest-only layer
mkdir -p /overlay
mount -t tmpfs tmp /overlay
mkdir -p /overlay/upper /overlay/work
chmod 1777 /overlay/upper
mount -t overlay -o lowerdir=/host/tmp,upperdir=/overlay/upper,workdir=/overlay/work \
    tmp /host/tmp || fail "mount /tmp overlay"
mount -t tmpfs run /host/run
mkdir -p "/host$ppm_share"
mount -t 9p -o trans=virtio,version=9p2000.L,cache=none,msize=@MSIZE@ ppmshare "/host$ppm_share" \
    || fail "mount shared directory"
echo "ppm-vcan-init: starting agent"
chroot /host "$ppm_python" -I -S "$ppm_tool" agent "$ppm_share"
echo "ppm-vcan-init: agent exited with status $?"
poweroff -f
'''


class VcanHarnessError(Exception):
    """Base of the harness's errors."""


class PrepareError(VcanHarnessError):
    """Fetching or unpacking the guest's kernel and busybox, or building the initramfs, failed."""


class GuestError(VcanHarnessError):
    """The QEMU guest did not boot, died, or did not answer a job in time."""


class VcanUnavailable(VcanHarnessError):
    """Neither a native vcan0 nor the QEMU guest can be had here; the message says why."""


# --------------------------------------------------------------------------------------------
# Running a command (shared by the native mode and the guest agent)


def run_command(argv: list[str], timeout: float, env: dict[str, str],
                cwd: str) -> subprocess.CompletedProcess:
    """Run argv in its own process group, capture its output as text, kill the group after.

    timeout is in seconds. Raises subprocess.TimeoutExpired (carrying the partial output) when
    it is exceeded, and OSError when argv cannot be started.
    """
    process = subprocess.Popen(argv, cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               errors='replace', start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(process.pid)
        stdout, stderr = process.communicate()
        raise subprocess.TimeoutExpired(argv, timeout, output=stdout, stderr=stderr) from None
    _kill_group(process.pid)  # leftovers of the command must not outlive it
    return subprocess.CompletedProcess(argv, process.returncode, stdout, stderr)


def _kill_group(process_group: int) -> None:
    try:
        os.killpg(process_group, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def command_environment(env: Optional[dict[str, str]]) -> dict[str, str]:
    """Return the host's environment updated with env, DDS discovery kept on loopback."""
    merged = dict(os.environ)
    merged.update(env or {})
    merged['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    merged.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
    return merged


# --------------------------------------------------------------------------------------------
# Native mode


def native_vcan_status(create: bool) -> tuple[bool, str]:
    """Say whether this host's kernel gives a usable vcan0 (creating it when create is set)."""
    if os.environ.get(DISABLE_NATIVE_ENV):
        return False, f'native vcan disabled by {DISABLE_NATIVE_ENV}'
    try:
        socket.socket(AF_CAN, socket.SOCK_RAW, CAN_RAW).close()
    except OSError as error:
        return False, f'no AF_CAN in this kernel (socket(AF_CAN) failed: {error})'
    interface = Path('/sys/class/net', CHANNEL)
    if interface.exists() and int((interface / 'flags').read_text(), 16) & IFF_UP:
        return True, f'AF_CAN and {CHANNEL} present'
    if not create:
        return False, f'AF_CAN present but no {CHANNEL} up (the fixture tries to create it)'
    commands = [['ip', 'link', 'set', 'dev', CHANNEL, 'up']]
    if not interface.exists():
        commands[:0] = [['modprobe', 'vcan'],
                        ['ip', 'link', 'add', 'dev', CHANNEL, 'type', 'vcan']]
    for command in commands:
        try:
            done = subprocess.run(command, capture_output=True, text=True,
                                  timeout=IP_COMMAND_TIMEOUT_S)
        except (OSError, subprocess.TimeoutExpired) as error:
            return False, f'cannot create {CHANNEL}: {" ".join(command)}: {error}'
        if done.returncode != 0:
            return False, (f'cannot create {CHANNEL}: {" ".join(command)}: '
                           f'{done.stderr.strip()}')
    return True, f'AF_CAN present, {CHANNEL} brought up'


class NativeVcan:
    """Commands run directly on this host, whose kernel has a vcan0."""

    mode = 'native'
    channel = CHANNEL

    def __init__(self, created: bool) -> None:
        self._created = created
        self.shared_dir = Path(tempfile.mkdtemp(prefix='ppm-vcan-'))

    def run(self, argv: list[str], timeout: float, env: Optional[dict[str, str]] = None, *,
            cwd: Optional[str] = None) -> subprocess.CompletedProcess:
        """Run argv with the host's environment updated by env; timeout in seconds."""
        return run_command(list(argv), timeout, command_environment(env), cwd or os.getcwd())

    def close(self) -> None:
        """Remove the shared directory, and vcan0 if this object created it."""
        shutil.rmtree(self.shared_dir, ignore_errors=True)
        if self._created:
            subprocess.run(['ip', 'link', 'delete', CHANNEL], capture_output=True,
                           timeout=IP_COMMAND_TIMEOUT_S)
            self._created = False

    def __enter__(self) -> 'NativeVcan':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Preparing the guest: kernel, modules, busybox, initramfs


def cache_dir() -> Path:
    """Return the directory holding the guest's kernel and initramfs."""
    return Path(os.environ.get(CACHE_DIR_ENV) or DEFAULT_CACHE_DIR)


def _build_inputs_digest() -> str:
    """Hash of what the initramfs is built from, so that a changed init forces a rebuild."""
    text = json.dumps([INIT_TEMPLATE, GUEST_MODULES, NINEP_MSIZE_BYTES, KERNEL_FILE])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_manifest(directory: Path) -> Optional[dict]:
    """Return the manifest of a complete, current preparation in directory, else None."""
    try:
        manifest = json.loads((directory / MANIFEST_FILE).read_text())
    except (OSError, ValueError):
        return None
    if manifest.get('build_inputs') != _build_inputs_digest():
        return None
    if not all((directory / name).is_file() for name in (KERNEL_FILE, INITRAMFS_FILE)):
        return None
    return manifest


def resolve_kernel_package() -> str:
    """Return the exact name of Debian's current amd64 kernel image package."""
    try:
        done = subprocess.run(['apt-cache', 'depends', KERNEL_META_PACKAGE],
                              capture_output=True, text=True, timeout=APT_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as error:
        raise PrepareError(f'apt-cache depends {KERNEL_META_PACKAGE}: {error}') from error
    for line in done.stdout.splitlines():
        key, _, value = line.strip().partition(':')
        if key == 'Depends' and value.strip().startswith('linux-image-'):
            return value.strip()
    raise PrepareError(f'apt-cache knows no kernel behind {KERNEL_META_PACKAGE} '
                       f'(run apt-get update): {done.stderr.strip()}')


def _apt_download(package: str, directory: Path) -> Path:
    command = ['apt-get', '-q', '-o', 'APT::Sandbox::User=root', 'download', package]
    try:
        done = subprocess.run(command, cwd=directory, capture_output=True, text=True,
                              timeout=APT_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as error:
        raise PrepareError(f'{" ".join(command)}: {error}') from error
    debs = sorted(directory.glob(f'{package}_*.deb'))
    if done.returncode != 0 or not debs:
        raise PrepareError(f'{" ".join(command)} failed (run apt-get update?): '
                           f'{done.stderr.strip()}')
    return debs[-1]


def _dpkg_extract(deb: Path, directory: Path) -> None:
    try:
        done = subprocess.run(['dpkg', '-x', str(deb), str(directory)], capture_output=True,
                              text=True, timeout=APT_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as error:
        raise PrepareError(f'dpkg -x {deb.name}: {error}') from error
    if done.returncode != 0:
        raise PrepareError(f'dpkg -x {deb.name} failed: {done.stderr.strip()}')


def _deb_version(deb: Path) -> str:
    return deb.name.split('_')[1].replace('%3a', ':')


def extract_vmlinux(bzimage: Path, target: Path) -> None:
    """Write the uncompressed ELF kernel held in a bzImage's payload to target.

    QEMU boots it directly (PVH entry point), which skips the kernel's own xz decompression:
    under TCG that alone took 8-16 s of the boot.
    """
    data = bzimage.read_bytes()
    if data[0x202:0x206] != b'HdrS':
        raise PrepareError(f'{bzimage} is not a bzImage (no HdrS boot header)')
    setup_sectors = data[0x1F1] or 4
    payload_offset, payload_length = struct.unpack_from('<II', data, 0x248)
    start = (setup_sectors + 1) * 512 + payload_offset
    payload = data[start:start + payload_length]
    if not payload.startswith(b'\xfd7zXZ\x00'):
        raise PrepareError(f'{bzimage}: payload is not xz-compressed')
    try:
        kernel = lzma.LZMADecompressor(format=lzma.FORMAT_XZ).decompress(payload)
    except lzma.LZMAError as error:
        raise PrepareError(f'{bzimage}: cannot decompress the payload: {error}') from error
    if not kernel.startswith(b'\x7fELF'):
        raise PrepareError(f'{bzimage}: payload is not an ELF kernel')
    partial = target.with_suffix('.partial')
    partial.write_bytes(kernel)
    partial.replace(target)


def read_modinfo(module: Path) -> dict[str, str]:
    """Return the key=value pairs of a kernel module's .modinfo ELF section."""
    data = module.read_bytes()
    if data[:4] != b'\x7fELF' or data[4] != 2 or data[5] != 1:
        raise PrepareError(f'{module} is not a little-endian ELF64 kernel module')
    (section_offset,) = struct.unpack_from('<Q', data, 0x28)
    entry_size, count, names_index = struct.unpack_from('<HHH', data, 0x3A)
    sections = [struct.unpack_from('<IIQQQQ', data, section_offset + index * entry_size)
                for index in range(count)]
    names_offset = sections[names_index][4]
    for name_offset, _, _, _, offset, size in sections:
        start = names_offset + name_offset
        if data[start:data.index(b'\0', start)] == b'.modinfo':
            pairs = (item.decode(errors='replace').partition('=')
                     for item in data[offset:offset + size].split(b'\0') if item)
            return {key: value for key, _, value in pairs}
    raise PrepareError(f'{module} has no .modinfo section')


def _module_name(name: str) -> str:
    return name.replace('-', '_')


def module_load_order(modules_dir: Path, targets: Iterable[str]) -> list[Path]:
    """Return the .ko files of targets and their dependencies, each after its dependencies."""
    index = {_module_name(path.name[:-3]): path for path in modules_dir.rglob('*.ko')}
    order: list[Path] = []
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name not in index:
            raise PrepareError(f'kernel module {name} not found under {modules_dir}')
        if index[name] in order:
            return
        if name in visiting:
            raise PrepareError(f'kernel module dependency cycle through {name}')
        visiting.add(name)
        depends = read_modinfo(index[name]).get('depends', '')
        for dependency in filter(None, depends.split(',')):
            visit(_module_name(dependency))
        visiting.discard(name)
        order.append(index[name])

    for target in targets:
        visit(_module_name(target))
    return order


def _cpio_entry(inode: int, name: str, mode: int, data: bytes = b'',
                rdev: tuple[int, int] = (0, 0)) -> bytes:
    """One member of a newc ("070701") cpio archive, owned by root."""
    encoded = name.encode() + b'\0'
    fields = (inode, mode, 0, 0, 1, 0, len(data), 0, 0, rdev[0], rdev[1], len(encoded), 0)
    entry = b'070701' + b''.join(b'%08x' % field for field in fields) + encoded
    entry += b'\0' * (-len(entry) % 4)
    return entry + data + b'\0' * (-len(data) % 4)


def build_initramfs(busybox: Path, modules: list[Path], target: Path) -> None:
    """Write a gzip'd newc cpio archive with busybox, the modules and the guest's /init."""
    init = INIT_TEMPLATE.replace('@MODULES@', ' '.join(module.name for module in modules))
    init = init.replace('@MSIZE@', str(NINEP_MSIZE_BYTES))
    members = [(name, stat.S_IFDIR | 0o755, b'') for name in
               ('bin', 'dev', 'lib', 'lib/modules', 'proc', 'sys', 'host', 'overlay')]
    members += [('bin/busybox', stat.S_IFREG | 0o755, busybox.read_bytes()),
                ('init', stat.S_IFREG | 0o755, init.encode())]
    members += [(f'lib/modules/{module.name}', stat.S_IFREG | 0o644, module.read_bytes())
                for module in modules]
    entries = [_cpio_entry(inode, *member) for inode, member in enumerate(members, start=1)]
    entries.append(_cpio_entry(len(members) + 1, 'dev/console', stat.S_IFCHR | 0o600,
                               rdev=(5, 1)))  # the kernel opens it for init's stdio
    entries.append(_cpio_entry(0, 'TRAILER!!!', 0))
    partial = target.with_suffix('.partial')
    with gzip.open(partial, 'wb', compresslevel=6) as archive:
        archive.write(b''.join(entries))
    partial.replace(target)


def prepare(refresh: bool = False, log: Callable[[str], None] = print) -> dict:
    """Fetch the kernel and busybox, build the initramfs; return the manifest (cached)."""
    directory = cache_dir()
    manifest = None if refresh else load_manifest(directory)
    if manifest is not None:
        log(f'vcan guest already prepared in {directory}: {manifest["kernel_package"]}')
        return manifest
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / '.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one preparation at a time per cache directory
        manifest = None if refresh else load_manifest(directory)
        if manifest is None:
            manifest = _prepare_locked(directory, log)
        return manifest


def _fetch_packages(work_dir: Path, log: Callable[[str], None]) -> tuple[str, Path, Path]:
    """Download the current kernel image and busybox-static; on failure apt-get update once."""
    def fetch() -> tuple[str, Path, Path]:
        kernel_package = resolve_kernel_package()
        log(f'fetching {kernel_package} and {BUSYBOX_PACKAGE}')
        return (kernel_package, _apt_download(kernel_package, work_dir),
                _apt_download(BUSYBOX_PACKAGE, work_dir))

    try:
        return fetch()
    except PrepareError as error:
        log(f'{error}\nrunning apt-get update (package lists stale or missing)')
        done = subprocess.run(['apt-get', '-q', 'update'], capture_output=True, text=True,
                              timeout=APT_TIMEOUT_S)
        if done.returncode != 0:
            raise PrepareError(f'apt-get update failed: {done.stderr.strip()}') from error
    return fetch()


def _prepare_locked(directory: Path, log: Callable[[str], None]) -> dict:
    with tempfile.TemporaryDirectory(dir=directory, prefix='prepare-') as work:
        work_dir = Path(work)
        kernel_package, kernel_deb, busybox_deb = _fetch_packages(work_dir, log)
        tree = work_dir / 'tree'
        _dpkg_extract(kernel_deb, tree)
        _dpkg_extract(busybox_deb, tree)
        kernels = sorted((tree / 'boot').glob('vmlinuz-*'))
        busybox = tree / 'bin' / 'busybox'
        if not kernels or not busybox.is_file():
            raise PrepareError('the packages hold no boot/vmlinuz-* or no bin/busybox')
        release = kernels[-1].name[len('vmlinuz-'):]
        modules = module_load_order(tree / 'lib' / 'modules' / release / 'kernel',
                                    GUEST_MODULES)
        log('guest modules: ' + ' '.join(module.name for module in modules))
        build_initramfs(busybox, modules, directory / INITRAMFS_FILE)
        extract_vmlinux(kernels[-1], directory / KERNEL_FILE)
    manifest = {'kernel_package': kernel_package, 'kernel_version': _deb_version(kernel_deb),
                'kernel_release': release, 'busybox_version': _deb_version(busybox_deb),
                'modules': [module.name for module in modules],
                'build_inputs': _build_inputs_digest()}
    (directory / MANIFEST_FILE).write_text(json.dumps(manifest, indent=2) + '\n')
    log(f'vcan guest prepared in {directory}')
    return manifest


# --------------------------------------------------------------------------------------------
# The QEMU guest


def qemu_status() -> tuple[bool, str]:
    """Say whether the QEMU guest can be booted here (possibly after prepare)."""
    if os.environ.get(DISABLE_QEMU_ENV):
        return False, f'QEMU disabled by {DISABLE_QEMU_ENV}'
    binary = shutil.which(QEMU_BINARY)
    if binary is None:
        return False, f'no {QEMU_BINARY} (Debian package qemu-system-x86): run tools/dev setup'
    manifest = load_manifest(cache_dir())
    if manifest is None:
        return True, f'{binary} present; guest not prepared yet in {cache_dir()}'
    return True, f'{binary} present; guest kernel {manifest["kernel_release"]} prepared'


def precompile_repository_packages(root: Path = REPO_ROOT) -> None:
    """Write the bytecode caches of the repository's own packages on the host.

    The guest sees / read-only, so without them every guest process compiles these modules
    again, which took seconds per process under TCG (PYTHONDONTWRITEBYTECODE is set here).
    """
    for package_init in sorted(root.glob('*/__init__.py')):
        compileall.compile_dir(package_init.parent, quiet=2)


def _die_with_parent() -> None:
    """Run in the QEMU child before exec: SIGTERM it when the process that started it dies."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


class QemuGuest:
    """One booted QEMU guest with a vcan0, running commands sent as job files over 9p.

    The guest shares the host's / read-only and ``shared_dir`` read-write, both at the host's
    paths, so commands see the same files and interpreter as on the host. Start it from the
    main thread: QEMU gets SIGTERM when the starting thread ends.
    """

    mode = 'qemu'
    channel = CHANNEL

    def __init__(self, boot_timeout: float = BOOT_TIMEOUT_S) -> None:
        directory = cache_dir()
        if load_manifest(directory) is None:
            raise GuestError(f'vcan guest not prepared in {directory}: run '
                             f'{Path(__file__).name} prepare')
        self._session_dir = Path(tempfile.mkdtemp(prefix='ppm-vcan-qemu-'))
        self.shared_dir = self._session_dir / 'shared'
        self._jobs_dir = self.shared_dir / JOBS_SUBDIR
        self._jobs_dir.mkdir(parents=True)
        self._console = self._session_dir / 'console.log'
        self._qemu_log = self._session_dir / 'qemu.log'
        self._job_numbers = itertools.count(1)
        self._lock = threading.Lock()
        self._process: Optional[subprocess.Popen] = None
        atexit.register(self.close)
        try:
            for path in (self.shared_dir, Path(sys.executable), Path(__file__).resolve()):
                if any(character.isspace() or character == '"' for character in str(path)):
                    raise GuestError(f'path unusable on the kernel command line: {path}')
            precompile_repository_packages()
            self._boot(directory, boot_timeout)
        except BaseException:
            self.close()
            raise

    def _boot(self, directory: Path, boot_timeout: float) -> None:
        kernel_arguments = ' '.join([
            'console=ttyS0', 'quiet', 'panic=-1', *GUEST_KERNEL_TUNING, f'ppm_channel={CHANNEL}',
            f'ppm_share={self.shared_dir}', f'ppm_python={sys.executable}',
            f'ppm_tool={Path(__file__).resolve()}'])
        command = [
            QEMU_BINARY, '-accel', 'tcg', '-cpu', QEMU_CPU_MODEL, '-smp', str(GUEST_CPUS),
            '-m', str(GUEST_MEMORY_MIB), '-nodefaults', '-no-reboot', '-nic', 'none',
            '-display', 'none', '-monitor', 'none', '-serial', f'file:{self._console}',
            '-kernel', str(directory / KERNEL_FILE),
            '-initrd', str(directory / INITRAMFS_FILE), '-append', kernel_arguments,
            '-virtfs', 'local,path=/,mount_tag=hostroot,security_model=none,readonly=on,'
                       'multidevs=remap',
            '-virtfs', f'local,path={self.shared_dir},mount_tag=ppmshare,'
                       'security_model=none,multidevs=remap']
        with open(self._qemu_log, 'wb') as qemu_log:
            self._process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=qemu_log,
                                             stderr=subprocess.STDOUT,
                                             preexec_fn=_die_with_parent)
        deadline = time.monotonic() + boot_timeout
        ready = self._jobs_dir / READY_FILE
        while not ready.exists():
            self._check_alive('while booting')
            if time.monotonic() > deadline:
                raise GuestError(f'guest not ready after {boot_timeout:.0f} s\n'
                                 + self.console_tail())
            time.sleep(POLL_INTERVAL_S)

    def console_tail(self) -> str:
        """Return the end of QEMU's own messages and of the guest's serial console."""
        parts = []
        for title, path in (('qemu', self._qemu_log), ('guest console', self._console)):
            try:
                text = path.read_text(errors='replace')[-CONSOLE_TAIL_CHARS:]
            except OSError:
                text = '(none)'
            parts.append(f'--- {title} ---\n{text.strip()}')
        return '\n'.join(parts)

    def _check_alive(self, doing: str) -> None:
        if self._process is None or self._process.poll() is not None:
            raise GuestError(f'QEMU exited {doing}\n' + self.console_tail())

    def run(self, argv: list[str], timeout: float, env: Optional[dict[str, str]] = None, *,
            cwd: Optional[str] = None) -> subprocess.CompletedProcess:
        """Run argv in the guest with the host's environment updated by env.

        timeout is in seconds of the command's own run time. Safe to call from several threads
        at once: the guest runs the commands concurrently. Raises subprocess.TimeoutExpired
        like subprocess.run, OSError when argv cannot start, GuestError when the guest fails.
        """
        with self._lock:
            self._check_alive('before a job')
            number = next(self._job_numbers)
        job = {'argv': [str(item) for item in argv], 'timeout': float(timeout),
               'env': command_environment(env), 'cwd': cwd or os.getcwd()}
        job_file = self._jobs_dir / f'{number:06d}.job'
        partial = job_file.with_suffix('.partial')
        partial.write_text(json.dumps(job))
        partial.replace(job_file)
        result_file = self._jobs_dir / f'{number:06d}.result'
        deadline = time.monotonic() + timeout + RESULT_GRACE_S
        while not result_file.exists():
            self._check_alive(f'during job {argv!r}')
            if time.monotonic() > deadline:
                raise GuestError(f'no result from the guest for {argv!r} within '
                                 f'{timeout + RESULT_GRACE_S:.0f} s')
            time.sleep(POLL_INTERVAL_S)
        result = json.loads(result_file.read_text())
        result_file.unlink()
        if 'oserror' in result:
            raise OSError(*result['oserror'])
        if result['timed_out']:
            raise subprocess.TimeoutExpired(argv, timeout, output=result['stdout'],
                                            stderr=result['stderr'])
        return subprocess.CompletedProcess(argv, result['returncode'], result['stdout'],
                                           result['stderr'])

    def close(self) -> None:
        """Stop QEMU and remove the session's files; safe to call more than once."""
        process, self._process = self._process, None
        if process is not None and process.poll() is None:
            process.terminate()
            try:
                process.wait(QEMU_STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        shutil.rmtree(self._session_dir, ignore_errors=True)

    def __enter__(self) -> 'QemuGuest':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# The agent (runs inside the guest, as a child of its init, with the host's interpreter)


def _serve_job(claimed: Path) -> None:
    job = json.loads(claimed.read_text())
    result: dict = {'timed_out': False, 'returncode': None, 'stdout': '', 'stderr': ''}
    try:
        done = run_command(job['argv'], job['timeout'], job['env'], job['cwd'])
        result.update(returncode=done.returncode, stdout=done.stdout, stderr=done.stderr)
    except subprocess.TimeoutExpired as expired:
        result.update(timed_out=True, stdout=expired.stdout or '', stderr=expired.stderr or '')
    except OSError as error:
        result['oserror'] = [error.errno, error.strerror, error.filename]
    partial = claimed.with_suffix('.partial-result')
    partial.write_text(json.dumps(result))
    partial.replace(claimed.with_suffix('.result'))
    claimed.unlink()


def agent_main(shared_dir: str) -> int:
    """Serve job files from shared_dir's job directory until told to stop."""
    jobs_dir = Path(shared_dir) / JOBS_SUBDIR
    ready = {'kernel': os.uname().release, 'channel_present':
             Path('/sys/class/net', CHANNEL).exists()}
    (jobs_dir / READY_FILE).write_text(json.dumps(ready))
    while True:
        for name in sorted(os.listdir(jobs_dir)):
            if name.endswith('.job'):
                claimed = jobs_dir / (name[:-len('.job')] + '.claimed')
                os.replace(jobs_dir / name, claimed)
                threading.Thread(target=_serve_job, args=(claimed,), daemon=True).start()
        time.sleep(POLL_INTERVAL_S)


# --------------------------------------------------------------------------------------------
# Choosing a mode, and the command line


def open_vcan(prepare_guest: bool = True) -> 'NativeVcan | QemuGuest':
    """Return a native vcan0 when the host has one, else a booted guest, else raise.

    Raises VcanUnavailable with both reasons when neither mode is possible; errors of a
    possible but broken QEMU mode (PrepareError, GuestError) are raised as they are.
    """
    existed = Path('/sys/class/net', CHANNEL).exists()
    native_ok, native_reason = native_vcan_status(create=True)
    if native_ok:
        return NativeVcan(created=not existed)
    qemu_ok, qemu_reason = qemu_status()
    if not qemu_ok:
        raise VcanUnavailable(f'{native_reason}; {qemu_reason}')
    if prepare_guest:
        prepare(log=lambda message: print(message, file=sys.stderr))
    return QemuGuest()


def _command_check() -> int:
    native_ok, native_reason = native_vcan_status(create=False)
    qemu_ok, qemu_reason = qemu_status()
    print(f'native vcan: {"available" if native_ok else "unavailable"}: {native_reason}')
    print(f'qemu guest: {"available" if qemu_ok else "unavailable"}: {qemu_reason}')
    mode = 'native' if native_ok else 'qemu' if qemu_ok else 'none'
    print(f'mode: {mode}')
    return 0 if mode != 'none' else 1


def _command_run(command: list[str], timeout: float) -> int:
    if command[:1] == ['--']:
        command = command[1:]
    if not command:
        print('vcan_vm.py run: no command given (vcan_vm.py run -- CMD...)', file=sys.stderr)
        return 2
    if os.environ.get(DISABLE_QEMU_ENV):
        print(f'vcan_vm.py run: QEMU disabled by {DISABLE_QEMU_ENV}', file=sys.stderr)
        return 2
    prepare(log=lambda message: print(message, file=sys.stderr))
    started = time.monotonic()
    with QemuGuest() as guest:
        booted = time.monotonic()
        try:
            done = guest.run(command, timeout)
        except subprocess.TimeoutExpired as expired:
            sys.stdout.write(expired.stdout or '')
            sys.stderr.write(expired.stderr or '')
            print(f'vcan_vm.py run: timed out after {timeout} s', file=sys.stderr)
            return 124
        except OSError as error:
            print(f'vcan_vm.py run: {error}', file=sys.stderr)
            return 127
    sys.stdout.write(done.stdout)
    sys.stderr.write(done.stderr)
    print(f'vcan_vm.py run: boot {booted - started:.1f} s, command '
          f'{time.monotonic() - booted:.1f} s', file=sys.stderr)
    return done.returncode if done.returncode >= 0 else 128 - done.returncode


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of the command line; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest='subcommand', required=True)
    prepare_parser = commands.add_parser('prepare', help='fetch kernel + busybox, build initrd')
    prepare_parser.add_argument('--refresh', action='store_true',
                                help='re-resolve and re-fetch even when cached')
    run_parser = commands.add_parser('run', help='boot a guest and run one command in it')
    run_parser.add_argument('--timeout', type=float, default=600.0,
                            help='seconds the command may take (default 600)')
    run_parser.add_argument('argv', nargs=argparse.REMAINDER, metavar='-- CMD')
    commands.add_parser('check', help='say which vcan mode is available, and why')
    agent_parser = commands.add_parser('agent', help=argparse.SUPPRESS)
    agent_parser.add_argument('shared_dir')
    arguments = parser.parse_args(argv)
    try:
        if arguments.subcommand == 'prepare':
            prepare(refresh=arguments.refresh)
            return 0
        if arguments.subcommand == 'run':
            return _command_run(arguments.argv, arguments.timeout)
        if arguments.subcommand == 'check':
            return _command_check()
        return agent_main(arguments.shared_dir)
    except VcanHarnessError as error:
        print(f'vcan_vm.py: {error}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
