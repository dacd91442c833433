"""Guards: what a trajectory must satisfy before it moves, and every setpoint while it moves.

A planned trajectory is sampled once per control cycle (the setpoints the drives will get) and
each sample is checked for, in this order of kinds:

* ``WORKSPACE``: the configured working mode's inverse kinematics (Cartesian motion) or the
  configured assembly mode's forward kinematics (joint motion) has no real solution;
* ``JOINT_POSITION``: a slider outside its position limits (:class:`PositionLimits`: the
  geometry's ``joint_limits`` intersected with the drives' software limits, if known);
* ``JOINT_VELOCITY`` / ``JOINT_ACCELERATION`` / ``JOINT_JERK``: first, second and third
  differences of consecutive setpoints over the cycle time beyond the drive limits;
* ``SINGULARITY``: a singularity margin below its reject threshold (serial legs, parallel
  E-B2 and theta, the chain A knee, the stroke ends; see ``SingularityMargins``);
* ``ASSEMBLY_MODE`` / ``WORKING_MODE``: the sample is not in the configured modes (the
  round trip through the other kinematics does not come back, i.e. ``identify_modes`` would
  name other modes);
* ``DISCONTINUITY``: the forward kinematics of joint motion jumps (platform faster than
  ``max_platform_speed_factor`` times its velocity limit between two samples).

The same rules are applied to each setpoint while moving by
:class:`~ppm_driver.motion.cycle_guard.CycleGuard`. Samples between the warn and the reject
thresholds are not violations; the planner slows the
segment down there (or rejects it with ``SINGULARITY_WARN`` if configured so).

:func:`check_trajectory` samples (:mod:`~ppm_driver.motion.sampling`) and checks a Ruckig
trajectory ``CHUNK_CYCLES`` cycles at a time, carrying what the checks need across the chunks,
so the memory of planning stays bounded whatever the duration.
"""

import dataclasses
import enum
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ppm_driver.kinematics import (
    Geometry, identify_modes, Joints, KinematicsError, MARGIN_FIELDS, MODE_ROUND_TRIP_TOLERANCE,
    Pose, solve_forward, solve_forward_batch, solve_inverse, solve_inverse_batch)
from ppm_driver.motion.config import MotionConfig
from ppm_driver.motion.generator import cycle_count, sample_positions
from ppm_driver.motion.position_limits import PositionLimits
from ppm_driver.motion.sampling import SampledPath, sample_path
from ppm_driver.motion.spaces import MotionSpace

#: [m] a kinematics round trip must come back this close (the displacement of F for a pose,
#: slider positions for joints): solve_inverse_checked's tolerance, one encoder count.
ROUND_TRIP_TOLERANCE = MODE_ROUND_TRIP_TOLERANCE
LIMIT_TOLERANCE = 1e-6        # relative slack on drive limits (sampling and rounding)
CHUNK_CYCLES = 2048           # samples checked at a time by check_trajectory


class ViolationKind(enum.Enum):
    """Why a sample is not acceptable."""

    WORKSPACE = 'outside the workspace'
    JOINT_POSITION = 'joint position limit'
    JOINT_VELOCITY = 'joint velocity limit'
    JOINT_ACCELERATION = 'joint acceleration limit'
    JOINT_JERK = 'joint jerk limit'
    SINGULARITY = 'singularity margin'
    SINGULARITY_WARN = 'singularity warning band (slow-down disabled)'
    ASSEMBLY_MODE = 'assembly mode change'
    WORKING_MODE = 'working mode change'
    DISCONTINUITY = 'forward kinematics jump'


#: Violations that slowing down (time scaling) can remove.
RATE_KINDS = frozenset({ViolationKind.JOINT_VELOCITY, ViolationKind.JOINT_ACCELERATION,
                        ViolationKind.JOINT_JERK})


@dataclasses.dataclass(frozen=True)
class Violation:
    """The first sample of one kind of violation: time [s] from the plan start and details."""

    kind: ViolationKind
    time: float
    detail: str

    def describe(self) -> str:
        """Return 'kind: detail'."""
        return f'{self.kind.value}: {self.detail}'


@dataclasses.dataclass(frozen=True)
class GuardReport:
    """Outcome of checking a sampled trajectory.

    ``violations`` holds the first violation of each kind, earliest first. ``min_margins``
    are the smallest singularity margins over the samples that have a solution (m or rad).
    ``peak_ratios`` are peak value / limit of the joint velocity, acceleration and jerk and of
    the platform velocity (overall and inside warning bands), over the samples before the
    first violation that slowing down cannot remove. ``warn_time`` is the first time [s]
    inside a warning band.
    """

    violations: Tuple[Violation, ...]
    min_margins: Dict[str, float]
    peak_ratios: Dict[str, float]
    warn_time: Optional[float]
    duration: float

    @property
    def ok(self) -> bool:
        """Return True if no sample violates anything."""
        return not self.violations

    @property
    def reason(self) -> Optional[str]:
        """Return the description of the earliest violation, or None."""
        if not self.violations:
            return None
        first = self.violations[0]
        same_time = [v.describe() for v in self.violations if v.time == first.time]
        return '; '.join(same_time)

    @property
    def first_violation_time(self) -> Optional[float]:
        """Return the time [s] of the earliest violation, or None."""
        return self.violations[0].time if self.violations else None

    def shifted(self, offset: float) -> 'GuardReport':
        """Return the report with every time moved by ``offset`` [s]."""
        return dataclasses.replace(
            self,
            violations=tuple(dataclasses.replace(v, time=v.time + offset)
                             for v in self.violations),
            warn_time=None if self.warn_time is None else self.warn_time + offset)

    @staticmethod
    def merge(reports: Sequence['GuardReport']) -> 'GuardReport':
        """Combine the reports of consecutive segments (already shifted to plan time)."""
        first: Dict[ViolationKind, Violation] = {}
        for report in reports:
            for violation in report.violations:
                if violation.kind not in first or violation.time < first[violation.kind].time:
                    first[violation.kind] = violation
        margins: Dict[str, float] = {}
        ratios: Dict[str, float] = {}
        for report in reports:
            for name, value in report.min_margins.items():
                margins[name] = min(value, margins.get(name, math.inf))
            for name, value in report.peak_ratios.items():
                ratios[name] = max(value, ratios.get(name, 0.0))
        warn = [r.warn_time for r in reports if r.warn_time is not None]
        return GuardReport(tuple(sorted(first.values(), key=lambda v: v.time)), margins, ratios,
                           min(warn) if warn else None, sum(r.duration for r in reports))

    @staticmethod
    def concatenate(chunks: Sequence['GuardReport']) -> 'GuardReport':
        """Combine the reports of consecutive chunks of one segment (segment times).

        As for one report, the peak ratios cover the samples before the first violation that
        slowing down cannot remove: chunks after the one holding it do not count.
        """
        counted = []
        for chunk in chunks:
            counted.append(chunk)
            if any(v.kind not in RATE_KINDS for v in chunk.violations):
                break
        merged = GuardReport.merge(list(chunks))
        ratios = GuardReport.merge(counted).peak_ratios
        return dataclasses.replace(merged, peak_ratios=ratios,
                                   duration=chunks[-1].duration if chunks else 0.0)


def threshold_values(level: Any) -> Dict[str, float]:
    """Return one threshold level (warn or reject) as field name -> value."""
    if isinstance(level, Mapping):
        return {name: float(level[name]) for name in MARGIN_FIELDS if name in level}
    return {name: float(getattr(level, name)) for name in MARGIN_FIELDS
            if hasattr(level, name)}


def check_path(geometry: Geometry, config: MotionConfig, space: MotionSpace,
               path: SampledPath, history: np.ndarray, allow_warn_band: bool = True,
               limits: Optional[PositionLimits] = None,
               pose_before: Optional[np.ndarray] = None) -> GuardReport:
    """Check every sample of ``path``; ``history`` holds >= 3 previous joint setpoints [m].

    Finite differences start from ``history`` so that the junction with what was already
    sent is checked too; ``pose_before`` (the pose of the sample before, from a previous
    chunk) does the same for the platform velocity. ``limits`` default to the strokes.
    """
    dt = config.cycle_time
    found: List[Violation] = []

    def first(kind: ViolationKind, mask: np.ndarray, describe) -> None:
        if np.any(mask):
            index = int(np.argmax(mask))
            found.append(Violation(kind, float(path.times[index]), describe(index)))

    first(ViolationKind.WORKSPACE, ~path.valid,
          lambda i: _workspace_detail(geometry, space, path, i))
    limits = limits or PositionLimits.of(geometry)
    first(ViolationKind.JOINT_POSITION, np.any(limits.outside(path.joints), axis=1),
          lambda i: limits.describe(path.joints[i]))

    derivatives = joint_differences(history, path.joints, dt)
    rates = config.joint_limits
    ratio_arrays: Dict[str, np.ndarray] = {}
    for order, (name, limit, kind) in enumerate((
            ('joint_velocity', rates.max_velocity, ViolationKind.JOINT_VELOCITY),
            ('joint_acceleration', rates.max_acceleration, ViolationKind.JOINT_ACCELERATION),
            ('joint_jerk', rates.max_jerk, ViolationKind.JOINT_JERK))):
        ratio = np.abs(derivatives[order]) / np.asarray(limit)
        ratio_arrays[name] = ratio
        with np.errstate(invalid='ignore'):
            over = np.any(ratio > 1.0 + LIMIT_TOLERANCE, axis=1)
        first(kind, over, lambda i, r=ratio, n=name: _ratio_detail(n, r[i]))

    reject = threshold_values(geometry.thresholds.reject)
    warn = threshold_values(geometry.thresholds.warn)
    below_reject = np.zeros(len(path.times), dtype=bool)
    below_warn = np.zeros(len(path.times), dtype=bool)
    with np.errstate(invalid='ignore'):
        for name in MARGIN_FIELDS:
            if name in reject:
                below_reject |= path.margins[name] < reject[name]
            if name in warn:
                below_warn |= path.margins[name] < warn[name]
    first(ViolationKind.SINGULARITY, below_reject,
          lambda i: _margin_detail(path, i, reject, 'reject'))
    in_warn = below_warn & ~below_reject
    if not allow_warn_band:
        first(ViolationKind.SINGULARITY_WARN, in_warn,
              lambda i: _margin_detail(path, i, warn, 'warn'))

    _check_modes(geometry, space, path, first)
    before = path.poses[:1] if pose_before is None else np.reshape(pose_before, (1, 3))
    platform = np.diff(np.vstack([before, path.poses]), axis=0) / dt
    platform_ratio = np.abs(platform) / np.asarray(config.task_limits.max_velocity)
    ratio_arrays['platform_velocity'] = platform_ratio
    ratio_arrays['platform_velocity_warn_band'] = np.where(in_warn[:, None], platform_ratio,
                                                           np.nan)
    if space is MotionSpace.JOINT:
        with np.errstate(invalid='ignore'):
            jump = np.any(platform_ratio > config.max_platform_speed_factor, axis=1)
        first(ViolationKind.DISCONTINUITY, jump,
              lambda i: f'platform step {np.round(platform[i] * dt, 6).tolist()} in one cycle')

    # Peak ratios over the samples that slowing down can help: before the first violation
    # of another kind (past it the plan is rejected anyway).
    hard = [v.time for v in found if v.kind not in RATE_KINDS]
    fixable = path.times < min(hard) if hard else np.ones(len(path.times), dtype=bool)
    ratios = {name: _nanmax(values[fixable]) for name, values in ratio_arrays.items()}
    min_margins = {name: _nanmin(path.margins[name]) for name in MARGIN_FIELDS}
    warn_time = float(path.times[int(np.argmax(in_warn))]) if np.any(in_warn) else None
    duration = float(path.times[-1]) if len(path.times) else 0.0
    return GuardReport(tuple(sorted(found, key=lambda v: v.time)), min_margins, ratios,
                       warn_time, duration)


def check_trajectory(geometry: Geometry, config: MotionConfig, space: MotionSpace,
                     trajectory, history: np.ndarray, allow_warn_band: bool = True,
                     limits: Optional[PositionLimits] = None
                     ) -> Tuple[GuardReport, np.ndarray, int]:
    """Sample a Ruckig trajectory once per cycle and check it, CHUNK_CYCLES samples at a time.

    Returns ``(report, last, count)``: the report over all samples (as :func:`check_path` of
    the whole path would give it), the last three joint setpoints [m] (the history of what
    follows; earlier rows from ``history`` for a short trajectory) and the number of samples.
    Memory is bounded by the chunk size, whatever the duration.
    """
    dt = config.cycle_time
    count = cycle_count(trajectory, dt)
    history = np.asarray(history, dtype=float)[-3:]
    reports: List[GuardReport] = []
    pose_before = None
    for first_cycle in range(1, count + 1, CHUNK_CYCLES):
        last_cycle = min(count, first_cycle + CHUNK_CYCLES - 1)
        times, positions = sample_positions(trajectory, dt, first_cycle, last_cycle)
        path = sample_path(geometry, space, times, positions,
                           None if pose_before is None else pose_before[2])
        reports.append(check_path(geometry, config, space, path, history, allow_warn_band,
                                  limits, pose_before))
        history = np.vstack([history, path.joints])[-3:]
        pose_before = path.poses[-1]
    return GuardReport.concatenate(reports), history, count


def joint_differences(history: np.ndarray, joints: np.ndarray,
                      dt: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return velocity, acceleration and jerk of each sample from backward differences.

    ``history`` (>= 3, 3) are the setpoints sent before ``joints`` (N, 3); the result arrays
    are (N, 3), the derivatives the drives see when they get one setpoint per ``dt``.
    """
    stacked = np.vstack([np.asarray(history, dtype=float)[-3:], joints])
    velocity = np.diff(stacked, axis=0) / dt
    acceleration = np.diff(velocity, axis=0) / dt
    jerk = np.diff(acceleration, axis=0) / dt
    count = len(joints)
    return velocity[-count:], acceleration[-count:], jerk[-count:]


def pose_weights(geometry: Geometry) -> np.ndarray:
    """Weights turning a pose difference (dy, dz, dbeta) into displacements of F [m]."""
    return np.array((1.0, 1.0, geometry.l7))


def wrapped(difference: np.ndarray) -> np.ndarray:
    """Return pose differences (..., 3) with the tilt difference wrapped into [-pi, pi)."""
    result = np.array(difference, dtype=float)
    result[..., 2] = np.remainder(result[..., 2] + np.pi, 2 * np.pi) - np.pi
    return result


def _check_modes(geometry: Geometry, space: MotionSpace, path: SampledPath, first) -> None:
    if not np.any(path.valid):
        return
    index = np.flatnonzero(path.valid)
    if space is MotionSpace.JOINT:
        back, ok = solve_inverse_batch(geometry, path.poses[index])
        error = np.max(np.abs(np.asarray(back) - path.joints[index]), axis=1)
        kind = ViolationKind.WORKING_MODE
    else:
        back, ok = solve_forward_batch(geometry, path.joints[index])
        error = np.max(np.abs(wrapped(np.asarray(back, dtype=float) - path.poses[index]))
                       * pose_weights(geometry), axis=1)
        kind = ViolationKind.ASSEMBLY_MODE
    with np.errstate(invalid='ignore'):
        bad_local = ~np.asarray(ok, dtype=bool) | ~(error <= ROUND_TRIP_TOLERANCE)
    mask = np.zeros(len(path.times), dtype=bool)
    mask[index[bad_local]] = True
    first(kind, mask, lambda i: _mode_detail(geometry, path, i))


def _mode_detail(geometry: Geometry, path: SampledPath, index: int) -> str:
    joints = Joints(*map(float, path.joints[index]))
    pose = Pose(*map(float, path.poses[index]))
    try:
        assembly, working = identify_modes(geometry, joints, pose)
    except KinematicsError as error:
        return f'modes of {joints} / {pose} not identified: {error}'
    return (f'{joints} / {pose} is in assembly mode {assembly} and working mode {working}; '
            f'configured {geometry.assembly_mode} and {geometry.working_mode}')


def _workspace_detail(geometry: Geometry, space: MotionSpace, path: SampledPath,
                      index: int) -> str:
    try:
        if space is MotionSpace.JOINT:
            joints = Joints(*map(float, path.joints[index]))
            solve_forward(geometry, joints)
            where = joints
        else:
            where = Pose(*map(float, path.poses[index]))
            solve_inverse(geometry, where)
    except KinematicsError as error:
        return str(error)
    return f'no real solution at {where}'


def _ratio_detail(name: str, ratio: np.ndarray) -> str:
    axis = int(np.nanargmax(ratio))
    return f'y{axis + 1} at {ratio[axis]:.3f} x its {name.replace("joint_", "")} limit'


def _margin_detail(path: SampledPath, index: int, thresholds: Dict[str, float],
                   level: str) -> str:
    parts = [f'{name} {path.margins[name][index]:.6g} < {level} {limit:.6g}'
             for name, limit in thresholds.items() if path.margins[name][index] < limit]
    return ', '.join(parts)


def _nanmax(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.nanmax(values)) if np.any(np.isfinite(values)) else 0.0


def _nanmin(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.nanmin(values)) if np.any(np.isfinite(values)) else math.nan
