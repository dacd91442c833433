r"""``ppm-plan``: plan a motion, run every guard over it and report (no drives, no ROS).

Examples::

    ppm-plan --geometry sorting_cell --from-pose pick --to-pose chute_left --json
    ppm-plan --geometry paper_example --units mm --from-pose -84.59,428.72,0.3045 \\
        --to-pose -84.59,450,-0.18 --space cartesian --plot plan.png
    ppm-plan --geometry sorting_cell --from-joints -0.16,0.7408,-0.6120 \\
        --to-joints -0.16,0.6704,-0.5568

A pose is ``Y,Z,BETA`` (lengths in ``--units``, beta in radians) or a named pose of the
geometry; joints are ``Y1,Y2,Y3``. ``--to-pose``/``--to-joints`` may be repeated: the targets
are chained in the order given. A pose must be one of the configured modes (the configured
assembly mode must give it back from its joints, solve_inverse_checked). A rejected plan is an
answer (exit 0, ``"ok": false``); bad input (including such a pose) exits 2 and an error in
planning exits 1, each with a message on stderr.
"""

import argparse
import json
import math
import sys
from typing import Dict, List, Optional, Sequence

from ppm_driver.kinematics import (
    Geometry, Joints, KinematicsError, load_geometry, MARGIN_FIELDS, Pose, solve_inverse_checked)
from ppm_driver.motion.config import load_motion_config
from ppm_driver.motion.errors import InvalidTargetError, MotionError
from ppm_driver.motion.plan import Plan
from ppm_driver.motion.planner import Planner
from ppm_driver.motion.spaces import MotionSpace, Target

EXIT_OK = 0
EXIT_PLANNING_ERROR = 1
EXIT_BAD_INPUT = 2
UNIT_SCALE = {'m': 1.0, 'mm': 1e-3}
ANGLE_MARGINS = frozenset({'parallel_theta'})


class _Targets(argparse.Action):
    """Collect --to-pose and --to-joints in the order given."""

    def __call__(self, parser, namespace, values, option_string=None):
        targets = list(getattr(namespace, 'targets', None) or [])
        targets.append((self.dest, values))
        namespace.targets = targets


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ppm-plan."""
    parser = argparse.ArgumentParser(
        prog='ppm-plan', description='Plan a jerk-limited motion of the 2T1R mechanism and '
        'check it against the workspace, drive limits, singularity margins and modes.')
    parser.add_argument('--geometry', required=True,
                        help='shipped geometry name (sorting_cell, paper_example) or YAML path')
    parser.add_argument('--motion-config', default='motion',
                        help='motion config name or YAML path (default: motion)')
    parser.add_argument('--units', choices=sorted(UNIT_SCALE), default='m',
                        help='length unit of poses and joints given and printed (default m)')
    start = parser.add_mutually_exclusive_group(required=True)
    start.add_argument('--from-pose', metavar='Y,Z,BETA|NAME', help='start pose')
    start.add_argument('--from-joints', metavar='Y1,Y2,Y3', help='start slider positions')
    parser.add_argument('--to-pose', metavar='Y,Z,BETA|NAME', action=_Targets, dest='pose',
                        help='target pose (repeat for a multi-point motion)')
    parser.add_argument('--to-joints', metavar='Y1,Y2,Y3', action=_Targets, dest='joints',
                        help='target slider positions (repeatable)')
    parser.add_argument('--space', choices=[s.value for s in MotionSpace], default='joint',
                        help='interpolate on the sliders (joint) or the platform (cartesian)')
    parser.add_argument('--speed-scaling', type=float, default=None,
                        help='time scaling in (0, 1] (default: the motion config)')
    parser.add_argument('--rate', type=float, default=None,
                        help='control rate [Hz] (default: the motion config)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', metavar='FILE.png',
                        help='plot joint position/velocity/acceleration/jerk and margins')
    return parser


VALUE_OPTIONS = ('--from-pose', '--from-joints', '--to-pose', '--to-joints')


def _join_negative_values(argv: Sequence[str]) -> List[str]:
    """Turn ``--to-pose -0.1,0.5,0`` into ``--to-pose=-0.1,0.5,0``.

    argparse would read the leading minus of the value as the start of an option.
    """
    result: List[str] = []
    index = 0
    while index < len(argv):
        token = argv[index]
        following = argv[index + 1] if index + 1 < len(argv) else None
        if token in VALUE_OPTIONS and following is not None and following.startswith('-') \
                and ',' in following:
            result.append(f'{token}={following}')
            index += 2
        else:
            result.append(token)
            index += 1
    return result


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ppm-plan; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    targets = getattr(args, 'targets', None) or []
    if not targets:
        parser.error('give at least one --to-pose or --to-joints')
    try:
        geometry = load_geometry(args.geometry)
        motion = load_motion_config(args.motion_config)
        if args.rate is not None:
            motion = motion.with_control_rate(args.rate)
        scale = UNIT_SCALE[args.units]
        start = (_parse_pose(geometry, args.from_pose, scale, '--from-pose')
                 if args.from_pose is not None
                 else _parse_joints(args.from_joints, scale, '--from-joints'))
        waypoints: List[Target] = [
            _parse_pose(geometry, text, scale, '--to-pose') if kind == 'pose'
            else _parse_joints(text, scale, '--to-joints') for kind, text in targets]
        start_joints = (solve_inverse_checked(geometry, start) if isinstance(start, Pose)
                        else start)
        plan = Planner(geometry, motion).plan(start_joints, waypoints, args.space,
                                              args.speed_scaling)
    except (ValueError, KinematicsError, InvalidTargetError) as error:
        # ValueError covers GeometryError and MotionConfigError (both are ValueErrors).
        print(f'ppm-plan: error: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except MotionError as error:
        print(f'ppm-plan: planning failed: {error}', file=sys.stderr)
        return EXIT_PLANNING_ERROR
    summary = summarize(plan, args.space, args.units)
    if args.plot:
        try:
            from ppm_driver.motion.plot import plot_plan
            plot_plan(plan, geometry, motion, args.plot)
        except OSError as error:
            print(f'ppm-plan: cannot write {args.plot}: {error}', file=sys.stderr)
            return EXIT_PLANNING_ERROR
        summary['plot'] = args.plot
    if args.json:
        print(json.dumps(summary))
    else:
        print(_text(summary))
    return EXIT_OK


def summarize(plan: Plan, space: str, units: str) -> Dict[str, object]:
    """Return the JSON-ready report of a plan (lengths in ``units``, angles in rad, times s)."""
    scale = UNIT_SCALE[units]
    report = plan.report
    margins = {name: _finite(value if name in ANGLE_MARGINS else value / scale)
               for name, value in report.min_margins.items()}
    return {
        'ok': plan.ok,
        'duration': round(plan.duration, 9),
        'reason': report.reason,
        'first_violation_time': report.first_violation_time,
        'min_margins': margins,
        'space': space,
        'length_unit': units,
        'violations': [{'kind': v.kind.name.lower(), 'time': v.time, 'detail': v.detail}
                       for v in report.violations],
        'segments': [{'waypoint': s.waypoint_index, 'space': s.space.value,
                      'duration': round(s.duration, 9), 'slowdown': s.slowdown,
                      'stop': s.is_stop} for s in plan.segments],
        'peak_ratios': {k: _finite(v) for k, v in report.peak_ratios.items()},
    }


def _finite(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


def _parse_numbers(text: str, option: str) -> List[float]:
    parts = [p.strip() for p in text.split(',')]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InvalidTargetError(f'{option} needs three comma-separated numbers, got '
                                 f'{text!r}') from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InvalidTargetError(f'{option} needs three finite numbers, got {text!r}')
    return values


def _parse_pose(geometry: Geometry, text: str, scale: float, option: str) -> Pose:
    if text in geometry.named_poses:
        return geometry.named_poses[text]
    if ',' not in text:
        known = ', '.join(sorted(geometry.named_poses))
        raise InvalidTargetError(f'{option} {text!r} is neither Y,Z,BETA nor a named pose '
                                 f'({known})')
    y, z, beta = _parse_numbers(text, option)
    return Pose(y * scale, z * scale, beta)


def _parse_joints(text: str, scale: float, option: str) -> Joints:
    return Joints(*(v * scale for v in _parse_numbers(text, option)))


def _text(summary: Dict[str, object]) -> str:
    lines = [f"{'OK' if summary['ok'] else 'REJECTED'}: {summary['space']} motion, "
             f"{summary['duration']:.3f} s in {len(summary['segments'])} segment(s)"]
    if not summary['ok']:
        lines.append(f"  first violation at t={summary['first_violation_time']:.4f} s: "
                     f"{summary['reason']}")
        for violation in summary['violations']:
            if violation['time'] == summary['first_violation_time']:
                continue
            lines.append(f"  also {violation['kind']} from t={violation['time']:.4f} s")
    for segment in summary['segments']:
        if segment['slowdown'] < 1.0:
            lines.append(f"  segment to waypoint {segment['waypoint']} slowed down to "
                         f"{segment['slowdown']:.3f} of its speed")
    unit = summary['length_unit']
    lines.append('  smallest margins: ' + ', '.join(
        f"{name} {value:.4g} {'rad' if name in ANGLE_MARGINS else unit}"
        for name, value in summary['min_margins'].items()
        if name in MARGIN_FIELDS and value is not None))
    return '\n'.join(lines)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
