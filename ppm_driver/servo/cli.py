"""``ppm-servo``: bring-up and commissioning of the three slider drives.

Commands (each opens the bus, and all but ``status`` reset and configure the drives, which
loses a previous homing):

* ``status``: read every drive by SDO (state, mode, position, and where the drive has them
  the error code 0x603F and what it reports of its units: 0x60A9, 0x60AA, the factor group);
  changes nothing.
* ``disable``: configure; the drives end in SWITCHED ON, torque off.
* ``enable``: configure, enable, hold position until Ctrl-C (or ``--hold`` seconds), disable.
* ``home``: configure, home (mode 6), report the positions, leave the drives switched on.
* ``move AXIS POS``: configure, [home with ``--home``], enable, ramp one axis to POS (the
  others hold), disable.

Exit status: 0 on success, 1 on a servo error (one line on stderr, no traceback: e.g. an EDS
that cannot be loaded names the file and the line), 2 on bad usage, 130 on Ctrl-C.
"""

import argparse
import logging
import math
import sys
import time
from typing import Iterator, List, Optional, Sequence

from ppm_driver.rt import set_switch_interval
from ppm_driver.servo.config import ServoConfig, load_servo_config
from ppm_driver.servo.errors import LimitError, ServoError
from ppm_driver.servo.status import SystemStatus
from ppm_driver.servo.system import DriveSystem

#: Default speed and acceleration of a commissioning move [m/s], [m/s^2].
DEFAULT_MOVE_SPEED = 0.02
DEFAULT_MOVE_ACCELERATION = 0.2
#: Cycles to wait after the ramp so the drive settles on the target.
SETTLE_CYCLES = 50
#: Timeout of one SYNC cycle wait in the CLI [s].
CYCLE_WAIT_S = 1.0
_UNITS = {'m': 1.0, 'mm': 1e-3}


def trapezoid(start: float, goal: float, speed: float, acceleration: float,
              dt: float) -> Iterator[float]:
    """Yield positions [m] every ``dt`` [s] from ``start`` to ``goal``, trapezoidal velocity.

    Speed [m/s] and acceleration [m/s^2] must be positive.  The last value is ``goal``.
    """
    distance = abs(goal - start)
    direction = 1.0 if goal >= start else -1.0
    ramp_time = speed / acceleration
    if distance < speed * ramp_time:              # triangle: never reaches full speed
        ramp_time = math.sqrt(distance / acceleration)
        speed = acceleration * ramp_time
    cruise_time = (distance - speed * ramp_time) / speed if speed > 0 else 0.0
    total = 2 * ramp_time + cruise_time
    steps = max(1, math.ceil(total / dt))
    for step in range(1, steps):
        t = min(step * dt, total)
        if t < ramp_time:
            travelled = 0.5 * acceleration * t * t
        elif t < ramp_time + cruise_time:
            travelled = 0.5 * speed * ramp_time + speed * (t - ramp_time)
        else:
            left = total - t
            travelled = distance - 0.5 * acceleration * left * left
        yield start + direction * min(travelled, distance)
    yield goal


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``ppm-servo``."""
    parser = argparse.ArgumentParser(
        prog='ppm-servo', description='Bring-up and commissioning of the three CiA 402 '
        'slider drives over CANopen.')
    parser.add_argument('--config', default='servo',
                        help='servo config: shipped name (servo, servo_sim) or YAML path')
    parser.add_argument('--interface', help='python-can interface, overrides the config '
                        '(socketcan, virtual, ...)')
    parser.add_argument('--channel', help='CAN channel, overrides the config (can0, vcan0)')
    parser.add_argument('--units', choices=sorted(_UNITS), default='m',
                        help='length unit of POS and of the printed positions')
    parser.add_argument('--reset-faults', action='store_true',
                        help='reset drive faults found after configuration')
    parser.add_argument('-v', '--verbose', action='store_true', help='log bus events')
    commands = parser.add_subparsers(dest='command', required=True)
    commands.add_parser('status', help='read the drives by SDO; changes nothing')
    commands.add_parser('disable', help='configure; drives end in SWITCHED ON (no torque)')
    enable = commands.add_parser('enable', help='enable and hold until Ctrl-C')
    enable.add_argument('--hold', type=float, default=None,
                        help='seconds to hold, then disable (default: until Ctrl-C)')
    enable.add_argument('--home', action='store_true', help='home first')
    commands.add_parser('home', help='home all axes (mode 6)')
    move = commands.add_parser('move', help='move one axis to a position')
    move.add_argument('axis', help='axis name (e.g. y1)')
    move.add_argument('position', type=float, help='target position (see --units)')
    move.add_argument('--speed', type=float, default=DEFAULT_MOVE_SPEED,
                      help=f'm/s (default {DEFAULT_MOVE_SPEED})')
    move.add_argument('--acceleration', type=float, default=DEFAULT_MOVE_ACCELERATION,
                      help=f'm/s^2 (default {DEFAULT_MOVE_ACCELERATION})')
    move.add_argument('--home', action='store_true', help='home first')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``ppm-servo``; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    unit = _UNITS[args.units]
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format='%(name)s: %(message)s')
    if not args.verbose:
        logging.getLogger('canopen').setLevel(logging.CRITICAL)   # our errors say it better
    try:
        config = load_servo_config(args.config).with_bus(args.interface, args.channel)
        # Process-wide, so the entry point's business: how long a thread may hold the GIL
        # while another waits (Python's 5 ms default delays the receive thread).
        set_switch_interval(config.python_switch_interval)
        if args.command == 'move':
            _check_move(config, args, unit)
        with DriveSystem(config) as system:
            return _run(system, config, args, unit)
    except ServoError as exc:
        print(f'ppm-servo: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('ppm-servo: interrupted', file=sys.stderr)
        return 130


def _check_move(config: ServoConfig, args: argparse.Namespace, unit: float) -> None:
    axis = config.axis(args.axis)
    position = args.position * unit
    if not axis.lower_limit <= position <= axis.upper_limit:
        raise LimitError(f'{axis.name}: {args.position} {args.units} is outside the software '
                         f'limits [{axis.lower_limit / unit:g}, {axis.upper_limit / unit:g}] '
                         f'{args.units}')
    if not (args.speed > 0 and args.acceleration > 0):
        raise LimitError('--speed and --acceleration must be positive')
    if args.speed > axis.max_velocity or args.acceleration > axis.max_acceleration:
        raise LimitError(f'{axis.name}: --speed/--acceleration above max_velocity '
                         f'{axis.max_velocity} m/s / max_acceleration {axis.max_acceleration}')


def _run(system: DriveSystem, config: ServoConfig, args: argparse.Namespace,
         unit: float) -> int:
    if args.command == 'status':
        return _print_probe(system, args.units, unit)
    system.configure()
    if args.reset_faults and system.faulted:
        system.reset_fault()
    if getattr(args, 'home', False) or args.command == 'home':
        print('homing ...', flush=True)
        system.home()
    if args.command in ('disable', 'home'):
        _print_status(system.status(), args.units, unit)
        return 0
    system.enable()
    try:
        if args.command == 'enable':
            _hold(system, args.hold)
        else:
            _move(system, config, args, unit)
        _print_status(system.status(), args.units, unit)
    finally:
        if not system.faulted:
            system.disable()
    return 0


def _hold(system: DriveSystem, hold: Optional[float]) -> None:
    print('enabled, holding position' + (f' for {hold:g} s' if hold else ' (Ctrl-C to stop)'),
          flush=True)
    end = time.monotonic() + hold if hold else math.inf
    while time.monotonic() < end:
        system.wait_for_cycle(CYCLE_WAIT_S)
        if system.faulted:
            raise system.faults()[0]


def _move(system: DriveSystem, config: ServoConfig, args: argparse.Namespace,
          unit: float) -> None:
    index = config.axis_names.index(config.axis(args.axis).name)
    current = list(system.actual_positions())
    goal = args.position * unit
    for position in trapezoid(current[index], goal, args.speed, args.acceleration,
                              config.cycle_time):
        setpoints = list(current)
        setpoints[index] = position
        system.wait_for_cycle(CYCLE_WAIT_S)
        system.send_setpoints(setpoints)
    system.wait_for_cycle(CYCLE_WAIT_S, cycles=SETTLE_CYCLES)
    if system.faulted:
        raise system.faults()[0]


def _print_probe(system: DriveSystem, units: str, unit: float) -> int:
    rows: List[str] = []
    ok = True
    for probe in system.probe():
        if not probe.reachable:
            ok = False
            rows.append(f'{probe.name:4} node {probe.node_id:3}  not reachable: {probe.error}')
            continue
        ok = ok and probe.error is None
        error_code = '-' if probe.error_code is None else f'0x{probe.error_code:04X}'
        rows.append(f'{probe.name:4} node {probe.node_id:3}  {probe.state:22} '
                    f'mode {probe.mode:2}  position {probe.position / unit:12.6f} {units}  '
                    f'error code {error_code}'
                    + (f'  units {probe.units}' if probe.units else '')
                    + (f'  ({probe.error})' if probe.error else ''))
        rows.extend(f'{probe.name:4} note: {note}' for note in probe.unit_notes)
    print('\n'.join(rows))
    return 0 if ok else 1


def _print_status(status: SystemStatus, units: str, unit: float) -> None:
    for axis in status.axes:
        position = '?' if axis.position is None else f'{axis.position / unit:.6f}'
        print(f'{axis.name:4} node {axis.node_id:3}  {axis.state:22} position {position} '
              f'{units}  homed {"yes" if axis.homed else "no"}'
              + (f'  fault: {axis.fault}' if axis.fault else ''))
    for fault in status.faults:
        print(f'fault: {fault}')


if __name__ == '__main__':
    sys.exit(main())
