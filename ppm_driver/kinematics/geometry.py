"""Geometry of the mechanism (Section 4's parameters) and the validation of its values.

:class:`Geometry` holds the link lengths, strokes, modes, named poses (destinations included)
and singularity thresholds in SI units and validates them on construction; the YAML file
layout and its loader are in :mod:`ppm_driver.kinematics.geometry_file`, the kinematic checks
of the named poses (reachable, in the configured modes, clear of singularities) in
:mod:`ppm_driver.kinematics.named_poses` (they need the solvers, which need a Geometry). Every
rule raises GeometryError naming the key:

* links: positive finite numbers; ``l6 < 2a + l7`` (Eq. (12) then has ``B + C < 0``, which
  keeps beta finite and the meaning of ``q`` fixed). ``b3_height`` is the height A3B3 of B3
  above the rail of loop II (None: ``l1``, the paper's model A_i B_i = l1 for i = 1, 2, 3).
* joint_limits: finite, lower < upper.  Modes: each sign +1 or -1.
* named_poses: home, pick, chute_left and chute_right present, each a Pose.
  ``destinations`` names named poses, each once, in file order.
* thresholds: a SingularityThresholds.
"""

import dataclasses
import math
import types
from typing import Any, Mapping, Optional, Tuple

from ppm_driver.kinematics.errors import GeometryError
from ppm_driver.kinematics.types import (AssemblyMode, DEFAULT_THRESHOLDS, Pose,
                                         SingularityThresholds, WorkingMode)

LINK_NAMES = ('a', 'l1', 'l2', 'l3', 'l4', 'l5', 'l6', 'l7')
JOINT_NAMES = ('y1', 'y2', 'y3')
REQUIRED_POSES = ('home', 'pick', 'chute_left', 'chute_right')

#: Relative rounding allowance of a square-root radicand (see SolverConstants).
ROOT_TOLERANCE = 1e-12


#: Poses and joints with a length coordinate beyond this many times the size of the
#: mechanism (its largest stroke end plus the sum of its lengths a, l1 .. l7: more than any
#: coordinate a configuration can have) are refused by the solvers with InvalidInputError:
#: there the closed forms lose the link lengths to rounding (y = 1e17 gives y1 = y).
COORDINATE_BOUND_FACTOR = 10.0

#: [rad] largest |beta| the solvers accept: one turn (the platform's tilt stays within
#: (-pi, pi); larger angles are the same pose, or a typo).
BETA_BOUND = 2.0 * math.pi


class SolverConstants:
    """Precomputed constants of a geometry for the solvers (SI: m, m^2)."""

    __slots__ = ('a', 'l1', 'l2', 'l3', 'l4', 'l5', 'l6', 'l7', 'b3_height', 'two_a', 'two_l2',
                 'two_l2_sq', 'knee_sq', 'two_l3', 'l4sq', 'l5sq', 'l6sq', 'l4sq_eps',
                 'l5sq_eps', 'l6sq_eps', 'disc_eps', 'fk_b', 'fk_b_sq', 'fk_c0',
                 'm', 'n', 'q', 'u', 'w', 'v', 'lower', 'upper', 'coordinate_bound',
                 'beta_bound')

    def __init__(self, geometry: 'Geometry') -> None:
        for name in LINK_NAMES:
            setattr(self, name, float(getattr(geometry, name)))
        self.b3_height = float(geometry.b3_height)
        self.two_a = 2.0 * self.a
        self.two_l2 = 2.0 * self.l2
        self.two_l2_sq = self.two_l2 * self.two_l2
        self.two_l3 = 2.0 * self.l3
        self.l4sq = self.l4 * self.l4
        self.l5sq = self.l5 * self.l5
        self.l6sq = self.l6 * self.l6
        self.fk_b = -4.0 * self.a * self.l7                                      # Eq. (12): B
        self.fk_b_sq = self.fk_b * self.fk_b
        self.fk_c0 = self.l6sq - 4.0 * self.a * self.a - self.l7 * self.l7  # C + (z - zc3)^2
        # Radicands negative by rounding only (a configuration exactly on a workspace
        # boundary) count as 0: ROOT_TOLERANCE relative to the square they are made of.
        self.l4sq_eps = ROOT_TOLERANCE * self.l4sq
        self.l5sq_eps = ROOT_TOLERANCE * self.l5sq
        self.l6sq_eps = ROOT_TOLERANCE * self.l6sq
        self.disc_eps = ROOT_TOLERANCE * self.fk_b_sq
        self.knee_sq = self.two_l2_sq * (1.0 + ROOT_TOLERANCE)
        self.m, self.n, self.q = (geometry.assembly_mode.m, geometry.assembly_mode.n,
                                  geometry.assembly_mode.q)
        self.u, self.w, self.v = (geometry.working_mode.u, geometry.working_mode.w,
                                  geometry.working_mode.v)
        self.lower = tuple(float(lower) for lower, _ in geometry.joint_limits)
        self.upper = tuple(float(upper) for _, upper in geometry.joint_limits)
        size = max(abs(end) for end in self.lower + self.upper) + sum(
            getattr(self, name) for name in LINK_NAMES)
        self.coordinate_bound = COORDINATE_BOUND_FACTOR * size
        self.beta_bound = BETA_BOUND


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclasses.dataclass(frozen=True, slots=True)
class Geometry:
    """Link lengths [m], slider strokes [m], default modes, named poses and thresholds.

    Parameters follow Section 4: rails 2a apart; ``A1B1 = A2B2 = l1``; ``A3B3 = b3_height``
    (None: ``l1``, the paper's model); ``B1C1 = C1D = l2``; ``DE = EC2 = l3``; ``B2C2 = l4``;
    ``B3C3 = l5``; ``C3F = l6``; ``EF = l7``. ``joint_limits`` holds the (lower, upper) stroke
    of y1, y2, y3. ``named_poses`` includes the ``destinations`` (their names, in file
    order). Construction validates everything (see the module docstring) and raises
    GeometryError.
    """

    a: float
    l1: float
    l2: float
    l3: float
    l4: float
    l5: float
    l6: float
    l7: float
    joint_limits: Tuple[Tuple[float, float], Tuple[float, float], Tuple[float, float]]
    assembly_mode: AssemblyMode
    working_mode: WorkingMode
    named_poses: Mapping[str, Pose] = dataclasses.field(hash=False)
    thresholds: SingularityThresholds = DEFAULT_THRESHOLDS
    name: str = 'custom'
    b3_height: Optional[float] = None
    destinations: Tuple[str, ...] = ()
    #: Constants the solvers precompute from the fields above (set on construction).
    constants: SolverConstants = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in LINK_NAMES:
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0.0):
                raise GeometryError(f'must be a positive finite length [m], got {value!r}',
                                    key=f'links.{name}')
        if self.b3_height is None:
            object.__setattr__(self, 'b3_height', self.l1)
        if not (_is_number(self.b3_height) and math.isfinite(self.b3_height)
                and self.b3_height > 0.0):
            raise GeometryError(f'must be a positive finite length [m], got '
                                f'{self.b3_height!r}', key='links.b3_height')
        object.__setattr__(self, 'b3_height', float(self.b3_height))
        if not self.l6 < 2.0 * self.a + self.l7:
            raise GeometryError(
                f'l6 = {self.l6!r} m must be shorter than 2a + l7 = {2 * self.a + self.l7!r} m '
                '(Eq. (12))', key='links.l6')
        self._check_limits()
        if not isinstance(self.assembly_mode, AssemblyMode):
            raise GeometryError(f'must be an AssemblyMode, got {self.assembly_mode!r}',
                                key='assembly_mode')
        if not isinstance(self.working_mode, WorkingMode):
            raise GeometryError(f'must be a WorkingMode, got {self.working_mode!r}',
                                key='working_mode')
        if not isinstance(self.thresholds, SingularityThresholds):
            raise GeometryError(f'must be SingularityThresholds, got {self.thresholds!r}',
                                key='singularity_thresholds')
        object.__setattr__(self, 'named_poses', types.MappingProxyType(dict(self.named_poses)))
        object.__setattr__(self, 'joint_limits',
                           tuple((float(lo), float(hi)) for lo, hi in self.joint_limits))
        self._check_destinations()
        self._check_named_poses()
        object.__setattr__(self, 'constants', SolverConstants(self))

    def _check_limits(self) -> None:
        limits = self.joint_limits
        if not isinstance(limits, (tuple, list)) or len(limits) != 3:
            raise GeometryError(f'needs 3 (lower, upper) pairs, got {limits!r}',
                                key='joint_limits')
        for joint, pair in zip(JOINT_NAMES, limits):
            key = f'joint_limits.{joint}'
            if not isinstance(pair, (tuple, list)) or len(pair) != 2:
                raise GeometryError(f'must be [lower, upper], got {pair!r}', key=key)
            lower, upper = pair
            if not all(_is_number(x) and math.isfinite(x) for x in pair):
                raise GeometryError(f'must be two finite numbers, got {list(pair)!r}', key=key)
            if not lower < upper:
                raise GeometryError(f'lower {lower!r} m must be below upper {upper!r} m',
                                    key=key)

    def _check_destinations(self) -> None:
        names = self.destinations
        if not isinstance(names, (tuple, list)):
            raise GeometryError(f'must be a sequence of pose names, got {names!r}',
                                key='destinations')
        object.__setattr__(self, 'destinations', tuple(names))
        for index, name in enumerate(self.destinations):
            key = f'destinations[{index}].name'
            if not isinstance(name, str) or not name:
                raise GeometryError(f'must be a non-empty string, got {name!r}', key=key)
            if name in self.destinations[:index]:
                raise GeometryError(f'destination {name!r} is listed twice', key=key)
            if name not in self.named_poses:
                raise GeometryError(f'destination {name!r} has no pose in named_poses',
                                    key=key)

    def _check_named_poses(self) -> None:
        for name in REQUIRED_POSES:
            if name not in self.named_poses:
                raise GeometryError(f'required pose {name!r} is missing', key='named_poses')
        for name, pose in self.named_poses.items():
            if not isinstance(pose, Pose):
                raise GeometryError(f'must be a Pose, got {pose!r}', key=self.pose_key(name))

    def pose_key(self, name: str) -> str:
        """Return the file key of pose ``name``: ``destinations[i]`` or ``named_poses.<name>``."""
        if name in self.destinations:
            return f'destinations[{self.destinations.index(name)}]'
        return f'named_poses.{name}'

    @property
    def coordinate_bound(self) -> float:
        """Return the largest |coordinate| [m] the solvers accept (COORDINATE_BOUND_FACTOR)."""
        return self.constants.coordinate_bound

    @property
    def modes(self) -> Tuple[AssemblyMode, WorkingMode]:
        """Return the configured (assembly_mode, working_mode)."""
        return self.assembly_mode, self.working_mode
