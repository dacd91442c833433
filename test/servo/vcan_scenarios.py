"""Servo scenarios with the driver and the fake drives as separate processes on vcan0.

Run with the venv python where vcan0 exists (natively, or inside the QEMU guest)::

    python test/servo/vcan_scenarios.py SCENARIO [SCENARIO ...] [--interface socketcan]
                                        [--channel vcan0] [--time-scale 4]

It starts ``ppm-fake-drive`` (``python -m ppm_driver.fake_drives.cli``) as its own process
on the channel (:class:`~ppm_driver.fake_drives.FakeDriveProcess`), with the drive profile
``--profile`` (default ``strict``), drives it with a :class:`~ppm_driver.servo.DriveSystem`
in this process, watches the bus with a third endpoint, runs the scenarios one after the
other (each starts with an NMT reset of the drives, so they share the fake process), and
prints one JSON line::

    {"ok": true, "scenarios": {"bringup": {"ok": true, "checks": {...}, "details": {...}}}}

With ``--interface virtual`` the fake drives run in this process instead (python-can's
virtual bus does not cross processes; the SYNC cycle is then a thread of the driver); with
``--interface ppm_ipc`` they run in their own process on the host, and the driver's SYNC
cycle in a process of its own: the unit tests run every scenario both ways.
``--time-scale`` multiplies the cycle time, heartbeat periods and every timeout (the QEMU
guest runs several times slower than the host).
"""

import argparse
import dataclasses
import json
import os
import pathlib
import sys
import threading
import time
import traceback
from typing import Callable, Dict, List, Optional, Tuple

REPO = pathlib.Path(__file__).resolve().parents[2]
for _path in (REPO, REPO / 'test'):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from ppm_driver.fake_drives import (DEFAULT_PROFILE, FakeDriveError,  # noqa: E402
                                    FakeDriveProcess, FakeDriveSet, FaultKind, PROFILES)
from ppm_driver.servo import (DriveFaultError, DriveSystem, ServoConfig,  # noqa: E402
                              ServoConfigError, ServoError, State)
from ppm_driver.servo.cli import trapezoid  # noqa: E402
from ppm_driver.servo.scaling import parse_drive_unit  # noqa: E402
from servo.servo_values import fixed_servo_config  # noqa: E402
from support.can_capture import Capture, wait_until  # noqa: E402

NODE_IDS = (1, 2, 3)
#: Stretch of all servo timing in the in-process tests (cycle 4 ms, heartbeat loss 1 s).
TEST_TIME_SCALE = 2.0
MASTER_HEARTBEAT_COB = 0x77F
#: How long the fake process may take to print its ready line [s] (times the time scale).
FAKE_READY_TIMEOUT_S = 20.0
#: Reply timeout of one control command to the fake process [s] (times the time scale).
CONTROL_TIMEOUT_S = 5.0
#: Move used by the scenarios [m], [m/s], [m/s^2].
MOVE_BY = (0.03, -0.02, 0.04)
MOVE_SPEED = 0.05
MOVE_ACCELERATION = 0.5
#: Time given to the drives to settle on the target after a move [s] (times the scale).
SETTLE_S = 2.0
#: Largest distance from the target after a move [m].
TARGET_TOLERANCE = 0.0005
#: A mid-move fault is injected after this share of the setpoints.
FAULT_AT_SHARE = 0.4

Checks = Dict[str, bool]
Details = Dict[str, object]


def scaled_config(config: ServoConfig, scale: float) -> ServoConfig:
    """Return ``config`` with cycle time, heartbeat periods and timeouts times ``scale``."""
    if scale == 1.0:
        return config
    timeouts = dataclasses.replace(
        config.timeouts, **{field.name: getattr(config.timeouts, field.name) * scale
                            for field in dataclasses.fields(config.timeouts)
                            if field.name != 'master_listen'})
    return dataclasses.replace(
        config, cycle_time=config.cycle_time * scale,
        heartbeat_period=min(config.heartbeat_period * scale, 60.0),
        master_heartbeat_period=min(config.master_heartbeat_period * scale, 60.0),
        drive_consumer_timeout=min(config.drive_consumer_timeout * scale, 65.0),
        pdo_timeout=config.pdo_timeout * scale, timeouts=timeouts)


def thread_dump() -> Dict[str, List[str]]:
    """Return the innermost frames of every thread (to show where a failed run stood)."""
    names = {thread.ident: thread.name for thread in threading.enumerate()}
    dump = {}
    for ident, frame in sys._current_frames().items():
        stack = traceback.extract_stack(frame)[-4:]
        dump[names.get(ident, str(ident))] = [
            f'{entry.filename.rsplit("/", 1)[-1]}:{entry.lineno} {entry.name}' for entry in stack]
    return dump


# ----------------------------------------------------------------------------------------
# Endpoints: the fake drives (in-process or a process) and a frame capture


def profile_config(config: ServoConfig, profile: str) -> ServoConfig:
    """Return ``config`` with the axis units the drive profile needs (e.g. rpm)."""
    keys = PROFILES[profile].servo_axis_keys()
    if not keys:
        return config
    try:
        units = {'velocity_unit': parse_drive_unit(keys['velocity_unit'], False),
                 'acceleration_unit': parse_drive_unit(keys['acceleration_unit'], True),
                 'counts_per_revolution': float(keys['counts_per_revolution'])}
    except ServoConfigError as exc:
        raise RuntimeError(f'profile {profile}: {exc}') from exc
    return dataclasses.replace(config, axes=tuple(dataclasses.replace(axis, **units)
                                                  for axis in config.axes))


class InProcessFakes:
    """Fake drives in this process (virtual bus)."""

    def __init__(self, channel: str, interface: str = 'virtual',
                 profile: str = DEFAULT_PROFILE) -> None:
        self.set = FakeDriveSet(channel, NODE_IDS, interface=interface, profile=profile)

    def inject(self, kind: FaultKind, node_id: int, **options: object) -> None:
        """Inject a fault now."""
        self.set.inject_fault(node_id, kind, **options)

    def clear(self, kind: FaultKind, node_id: int) -> None:
        """Undo a lasting fault."""
        self.set[node_id].clear_fault(kind)

    def positions(self) -> Dict[int, int]:
        """Position actual values of the fake drives [counts]."""
        return {drive.node_id: drive.position for drive in self.set}

    def close(self) -> None:
        """Stop the fakes."""
        self.set.close()


class ProcessFakes:
    """``ppm-fake-drive`` as a separate process (FakeDriveProcess), controlled through stdin."""

    def __init__(self, interface: str, channel: str, scale: float,
                 profile: str = DEFAULT_PROFILE) -> None:
        try:
            self._process = FakeDriveProcess(
                interface, channel, NODE_IDS, profile=profile,
                env=dict(os.environ, PYTHONPATH=str(REPO)),
                ready_timeout=FAKE_READY_TIMEOUT_S * scale)
        except FakeDriveError as exc:
            raise RuntimeError(f'fake drive process not ready: {exc}') from exc
        self._scale = scale

    def command(self, text: str) -> dict:
        """Send one control command, return its JSON reply."""
        return self._process.command(text, CONTROL_TIMEOUT_S * self._scale)

    def inject(self, kind: FaultKind, node_id: int, **options: object) -> None:
        """Inject a fault now."""
        extra = ' '.join(f'{key}={value}' for key, value in options.items())
        reply = self.command(f'fault {kind.value} {node_id} {extra}'.strip())
        if not reply.get('ok'):
            raise RuntimeError(f'fault injection failed: {reply}')

    def clear(self, kind: FaultKind, node_id: int) -> None:
        """Undo a lasting fault."""
        self.command(f'clear {kind.value} {node_id}')

    def positions(self) -> Dict[int, int]:
        """Position actual values of the fake drives [counts]."""
        reply = self.command('positions')
        return {int(node): int(value) for node, value in reply.get('positions', {}).items()}

    def stderr(self) -> str:
        """Return the last line the process wrote to its standard error."""
        return self._process.last_error()

    def close(self) -> None:
        """Stop the process (stdin closed; killed if it does not exit)."""
        self._process.close()


@dataclasses.dataclass
class Environment:
    """What a scenario gets besides the DriveSystem."""

    config: ServoConfig
    fakes: object
    capture: Capture
    scale: float


# ----------------------------------------------------------------------------------------
# Scenarios: each returns (checks, details)


def _states(system: DriveSystem) -> List[str]:
    return [axis.state for axis in system.status().axes]


def _move(system: DriveSystem, env: Environment, on_share: Optional[Callable[[], None]] = None,
          share: float = FAULT_AT_SHARE) -> Tuple[List[float], int]:
    """Stream a trapezoid move of every axis by MOVE_BY; return (targets, setpoints sent)."""
    start = system.actual_positions()
    targets = [p + d for p, d in zip(start, MOVE_BY)]
    paths = [list(trapezoid(s, g, MOVE_SPEED, MOVE_ACCELERATION, env.config.cycle_time))
             for s, g in zip(start, targets)]
    length = max(len(path) for path in paths)
    sent = 0
    for step in range(length):
        if on_share is not None and step == int(length * share):
            on_share()
        system.wait_for_cycle(1.0 * env.scale)
        if system.faulted:
            break
        system.send_setpoints([path[min(step, len(path) - 1)] for path in paths])
        sent += 1
    return targets, sent


def scenario_bringup(system: DriveSystem, env: Environment) -> Tuple[Checks, Details]:
    """Configure (SWITCHED ON) then enable (OPERATION ENABLED) three drives."""
    system.configure()
    configured = _states(system)
    system.enable()
    enabled = _states(system)
    checks = {
        'configured_switched_on': configured == [State.SWITCHED_ON.value] * 3,
        'enabled': enabled == [State.OPERATION_ENABLED.value] * 3,
        'no_fault': not system.faulted,
    }
    return checks, {'configured': configured, 'enabled': enabled}


def scenario_move(system: DriveSystem, env: Environment) -> Tuple[Checks, Details]:
    """Stream a move; every axis ends at its target, and the fakes' counts agree."""
    system.configure()
    system.enable()
    targets, _ = _move(system, env)
    streamed = time.monotonic()
    at_target = wait_until(lambda: all(abs(f - t) <= TARGET_TOLERANCE for f, t in
                                       zip(system.actual_positions(), targets)),
                           SETTLE_S * env.scale)
    settle_s = time.monotonic() - streamed
    final = system.actual_positions()
    counts = env.fakes.positions()
    expected_counts = {axis.node_id: axis.scaling.position_to_counts(target)
                       for axis, target in zip(env.config.axes, targets)}
    checks = {
        'no_fault': not system.faulted,
        'at_target': at_target,
        'fake_counts_match': all(
            abs(counts.get(node, 0) - value) <= env.config.axes[0].counts_per_metre
            * TARGET_TOLERANCE for node, value in expected_counts.items()),
    }
    return checks, {'targets': targets, 'final': list(final), 'fake_counts': counts,
                    'settle_s': round(settle_s, 3),
                    'faults': [str(f) for f in system.faults()]}


def _frames_with(frames: List[Tuple[int, bytes, bool]], cob_id: int) -> List[bytes]:
    return [data for can_id, data, error, _ in frames if can_id == cob_id and not error]


def scenario_frames(system: DriveSystem, env: Environment) -> Tuple[Checks, Details]:
    """Check the COB-IDs and payloads on the bus against CiA 301 / CiA 402."""
    system.configure()
    system.enable()
    _move(system, env)
    env.fakes.inject(FaultKind.EMCY_FAULT, 2, code=0x2310)
    wait_until(lambda: system.faulted, 2.0 * env.scale)
    time.sleep(0.1 * env.scale)
    frames = env.capture.frames()
    checks: Checks = {}
    for node in NODE_IDS:
        nmt = _frames_with(frames, 0x000)
        checks[f'nmt_reset_{node}'] = bytes([0x81, node]) in nmt
        checks[f'nmt_start_{node}'] = bytes([0x01, node]) in nmt
        requests = _frames_with(frames, 0x600 + node)
        responses = _frames_with(frames, 0x580 + node)
        # Device type 0x1000 is read (upload) before any CiA 402 object is written.
        device_type = [i for i, r in enumerate(requests) if r[:4] == bytes([0x40, 0, 0x10, 0])]
        profile_writes = [i for i, r in enumerate(requests)
                          if r[0] & 0xE0 == 0x20 and r[2] >= 0x60]
        checks[f'sdo_read_device_type_{node}'] = bool(device_type) and bool(profile_writes) \
            and device_type[0] < profile_writes[0]
        checks[f'sdo_device_type_answer_{node}'] = \
            bytes([0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]) in responses
        # Producer heartbeat time 0x1017 = 100 ms: expedited download of 2 bytes (0x2B).
        period_ms = round(env.config.heartbeat_period * 1000)
        checks[f'sdo_heartbeat_write_{node}'] = any(
            r[:6] == bytes([0x2B, 0x17, 0x10, 0x00]) + period_ms.to_bytes(2, 'little')
            for r in requests)
        checks[f'sdo_all_8_bytes_{node}'] = all(len(r) == 8 for r in requests + responses)
        heartbeats = _frames_with(frames, 0x700 + node)
        checks[f'bootup_{node}'] = bytes([0x00]) in heartbeats
        checks[f'heartbeat_operational_{node}'] = bytes([0x05]) in heartbeats
        rpdo = _frames_with(frames, 0x200 + node)
        checks[f'rpdo1_{node}'] = bool(rpdo) and all(len(d) == 6 for d in rpdo)
        tpdo1 = _frames_with(frames, 0x180 + node)
        checks[f'tpdo1_{node}'] = bool(tpdo1) and all(len(d) == 6 for d in tpdo1)
        tpdo2 = _frames_with(frames, 0x280 + node)
        checks[f'tpdo2_{node}'] = bool(tpdo2) and all(len(d) == 4 for d in tpdo2)
        # Operation enabled seen in TPDO1's statusword (bits 0-3, 5, 6 coding 0x27).
        checks[f'tpdo1_operation_enabled_{node}'] = any(
            int.from_bytes(d[:2], 'little') & 0x6F == 0x27 for d in tpdo1)
        # RPDO1 carries enable operation (0x000F) at some point.
        checks[f'rpdo1_enable_operation_{node}'] = any(
            int.from_bytes(d[:2], 'little') == 0x000F for d in rpdo)
    sync = _frames_with(frames, 0x080)
    checks['sync_empty'] = bool(sync) and all(len(d) == 0 for d in sync)
    checks['master_heartbeat'] = bytes([0x05]) in _frames_with(frames, MASTER_HEARTBEAT_COB)
    emcy = _frames_with(frames, 0x082)
    checks['emcy_node2'] = any(len(d) == 8 and d[:2] == bytes([0x10, 0x23]) for d in emcy)
    expected = {0x000, 0x080, MASTER_HEARTBEAT_COB}
    for node in NODE_IDS:
        expected |= {0x080 + node, 0x180 + node, 0x200 + node, 0x280 + node, 0x580 + node,
                     0x600 + node, 0x700 + node}
    seen = {can_id for can_id, _, error, _ in frames if not error}
    checks['only_expected_cob_ids'] = seen <= expected
    return checks, {'frames': len(frames), 'unexpected': sorted(hex(c) for c in seen - expected),
                    'sync_frames': len(sync)}


def _fault_checks(system: DriveSystem, env: Environment, node: int) -> Checks:
    """Check what every fault must give: detected, named, all axes stopped, refused."""
    detected = wait_until(lambda: any(getattr(f, 'node_id', None) == node
                                      for f in system.faults()), 3.0 * env.scale)
    faults = system.faults()
    stopped = wait_until(lambda: State.OPERATION_ENABLED.value not in _states(system),
                         2.0 * env.scale)
    try:
        system.send_setpoints(system.actual_positions())
        refused = False
    except DriveFaultError:
        refused = True
    return {
        'fault_detected': detected,
        'fault_names_node': any(getattr(f, 'node_id', None) == node for f in faults),
        'all_axes_stopped': stopped,
        'setpoints_refused': refused,
    }


def scenario_fault(system: DriveSystem, env: Environment) -> Tuple[Checks, Details]:
    """EMCY fault of drive 2 mid-move: detected, all stop, refused, reset, enable again."""
    system.configure()
    system.enable()
    _move(system, env, on_share=lambda: env.fakes.inject(FaultKind.EMCY_FAULT, 2))
    checks = _fault_checks(system, env, 2)
    checks['emcy_code'] = any(getattr(f, 'emcy_code', None) == 0x2310 for f in system.faults())
    faults = [str(f) for f in system.faults()]
    wait_until(lambda: State.QUICK_STOP_ACTIVE.value not in _states(system), 2.0 * env.scale)
    system.reset_fault()
    checks['reset_to_switched_on'] = _states(system) == [State.SWITCHED_ON.value] * 3
    system.enable()
    checks['enabled_again'] = _states(system) == [State.OPERATION_ENABLED.value] * 3
    return checks, {'faults': faults}


def scenario_silent(system: DriveSystem, env: Environment) -> Tuple[Checks, Details]:
    """Drive 3 goes silent mid-move: heartbeat loss detected, all stop, reset refused."""
    system.configure()
    system.enable()
    _move(system, env, on_share=lambda: env.fakes.inject(FaultKind.SILENT, 3))
    checks = _fault_checks(system, env, 3)
    try:
        system.reset_fault()
        checks['reset_refused_while_silent'] = False
    except ServoError:
        checks['reset_refused_while_silent'] = True
    # While silent the drive misses the master's heartbeat too and stops itself (0x1016).
    time.sleep(env.config.drive_consumer_timeout + 0.2 * env.scale)
    env.fakes.clear(FaultKind.SILENT, 3)
    # Back on the bus, the drive reports the fault it took itself (no master heartbeat).
    back = wait_until(lambda: system.status().axes[2].heartbeat_ok
                      and system.status().axes[2].state == State.FAULT.value, 3.0 * env.scale)
    checks['back_in_fault'] = back
    faults = [str(f) for f in system.faults()]
    if back:
        system.reset_fault()
        system.enable()
        checks['enabled_after_reset'] = _states(system) == [State.OPERATION_ENABLED.value] * 3
    return checks, {'faults': faults}


SCENARIOS: Dict[str, Callable[[DriveSystem, Environment], Tuple[Checks, Details]]] = {
    'bringup': scenario_bringup,
    'move': scenario_move,
    'frames': scenario_frames,
    'fault': scenario_fault,
    'silent': scenario_silent,
}


def run_scenarios(names: List[str], interface: str = 'virtual', channel: str = 'ppm_scenario',
                  scale: float = 1.0, cycle_time: Optional[float] = None,
                  profile: str = DEFAULT_PROFILE) -> dict:
    """Run scenarios one after the other on one set of fakes; return the result mapping.

    ``cycle_time`` [s] overrides the scaled SYNC period (an emulated guest needs a slow one);
    ``profile`` is the fake drives' profile.
    """
    unknown = [name for name in names if name not in SCENARIOS]
    if unknown:
        raise ValueError(f'unknown scenarios {unknown}; known: {sorted(SCENARIOS)}')
    config = scaled_config(fixed_servo_config().with_bus(interface, channel), scale)
    config = profile_config(config, profile)
    if cycle_time is not None:
        config = dataclasses.replace(config, cycle_time=cycle_time)
    capture = Capture(interface, channel)
    fakes = InProcessFakes(channel, profile=profile) if interface == 'virtual' else \
        ProcessFakes(interface, channel, scale, profile)
    env = Environment(config=config, fakes=fakes, capture=capture, scale=scale)
    results = {}
    try:
        for name in names:
            capture.restart()
            try:
                with DriveSystem(config) as system:
                    try:
                        checks, details = SCENARIOS[name](system, env)
                    except ServoError as exc:
                        checks = {'no_servo_error': False}
                        details = {'error': f'{type(exc).__name__}: {exc}'}
                    if not all(checks.values()):
                        status = system.status()
                        details['status'] = {
                            'cycles': status.cycles, 'overruns': status.cycle_overruns,
                            'bus_ok': status.bus_ok, 'bus_error': status.bus_error,
                            'states': [a.state for a in status.axes],
                            'faults': list(status.faults)}
                        details['threads'] = thread_dump()
                        if isinstance(fakes, ProcessFakes):
                            details['fake_stderr'] = fakes.stderr()
                        details['last_frames'] = [
                            f'{can_id:03X}:{data.hex()}' for can_id, data, *_ in capture.frames()
                            if can_id in (0x080, 0x181, 0x201)][-60:]
            except ServoError as exc:
                checks = {'no_servo_error': False}
                details = {'error': f'{type(exc).__name__}: {exc}'}
            results[name] = {'ok': bool(checks) and all(checks.values()), 'checks': checks,
                             'details': details}
    finally:
        fakes.close()
        capture.close()
    return {'interface': interface, 'channel': channel, 'time_scale': scale, 'profile': profile,
            'cycle_time': config.cycle_time,
            'ok': all(result['ok'] for result in results.values()), 'scenarios': results}


def main(argv: Optional[List[str]] = None) -> int:
    """Run the scenario named on the command line and print its JSON result line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenarios', nargs='+', choices=sorted(SCENARIOS), metavar='SCENARIO',
                        help=f'one or more of {", ".join(sorted(SCENARIOS))}')
    parser.add_argument('--interface', default='socketcan')
    parser.add_argument('--channel', default='vcan0')
    parser.add_argument('--time-scale', type=float, default=1.0,
                        help='factor on cycle time, heartbeat periods and timeouts')
    parser.add_argument('--cycle-time', type=float, default=None,
                        help='SYNC period [s], overriding the scaled one')
    parser.add_argument('--profile', choices=sorted(PROFILES), default=DEFAULT_PROFILE,
                        help='profile of the fake drives')
    args = parser.parse_args(argv)
    result = run_scenarios(args.scenarios, args.interface, args.channel, args.time_scale,
                           args.cycle_time, args.profile)
    print(json.dumps(result), flush=True)
    return 0 if result['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
