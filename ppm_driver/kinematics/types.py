"""Value types of the kinematics layer: poses, joints, modes, solutions, singularity margins.

All are frozen dataclasses holding floats in SI units (metres, radians). Poses and joints are
checked on construction: a NaN, an infinity or a non-number raises InvalidInputError.
"""

import dataclasses
import itertools
import math
from typing import Any, Iterable, Mapping, Optional, Tuple

import numpy as np

from ppm_driver.kinematics.errors import InvalidInputError

_BRANCHES = (1, -1)


def _check_finite(owner: str, names: Tuple[str, ...], values: Tuple[Any, ...]) -> None:
    """Raise InvalidInputError unless every value is a finite real number."""
    for name, value in zip(names, values):
        try:
            finite = math.isfinite(value)
        except TypeError:
            raise InvalidInputError(
                f'{owner}.{name} must be a real number, got {value!r}') from None
        if not finite:
            raise InvalidInputError(f'{owner}.{name} must be finite, got {value!r}')


def _vector3(owner: str, values: Any) -> np.ndarray:
    """Return ``values`` as a float array of shape (3,) or raise InvalidInputError."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{owner} needs 3 real numbers, got {values!r}') from None
    if array.shape != (3,):
        raise InvalidInputError(f'{owner} needs an array of shape (3,), got {array.shape}')
    return array


@dataclasses.dataclass(frozen=True, slots=True)
class Pose:
    """Platform pose: reference point E = O' at (y, z) [m] and tilt ``beta`` [rad].

    ``beta`` is the rotation of the platform about the rail-parallel (y) axis through E; F, the
    far end of the platform bar EF, is at ``(a - l7 cos(beta), y, z + l7 sin(beta))``.
    """

    y: float
    z: float
    beta: float

    def __post_init__(self) -> None:
        _check_finite('Pose', ('y', 'z', 'beta'), (self.y, self.z, self.beta))

    def as_array(self) -> np.ndarray:
        """Return ``[y, z, beta]`` as an array of shape (3,)."""
        return np.array((self.y, self.z, self.beta), dtype=float)

    @classmethod
    def from_array(cls, values: Any) -> 'Pose':
        """Build a pose from ``[y, z, beta]`` (any sequence or array of shape (3,))."""
        array = _vector3('Pose', values)
        return cls(float(array[0]), float(array[1]), float(array[2]))


@dataclasses.dataclass(frozen=True, slots=True)
class Joints:
    """Slider positions ``y1``, ``y2``, ``y3`` [m] along the rails (actuated P11, P21, P31)."""

    y1: float
    y2: float
    y3: float

    def __post_init__(self) -> None:
        _check_finite('Joints', ('y1', 'y2', 'y3'), (self.y1, self.y2, self.y3))

    def as_array(self) -> np.ndarray:
        """Return ``[y1, y2, y3]`` as an array of shape (3,)."""
        return np.array((self.y1, self.y2, self.y3), dtype=float)

    @classmethod
    def from_array(cls, values: Any) -> 'Joints':
        """Build joints from ``[y1, y2, y3]`` (any sequence or array of shape (3,))."""
        array = _vector3('Joints', values)
        return cls(float(array[0]), float(array[1]), float(array[2]))


def _check_branches(owner: str, names: Tuple[str, ...], values: Tuple[Any, ...]) -> None:
    for name, value in zip(names, values):
        if isinstance(value, bool) or value not in _BRANCHES:
            raise InvalidInputError(f'{owner}.{name} must be +1 or -1, got {value!r}')


@dataclasses.dataclass(frozen=True, slots=True)
class AssemblyMode:
    """Branches of the direct kinematics (the paper's signs in Eqs. (10)-(12)), each +1 or -1.

    Geometric meaning (x-z plane seen with x to the right and z up):

    * ``m``: sign of ``z - l1`` (Eq. (10)); +1 when E is above B2 (above the rail blocks).
    * ``n``: sign of ``zc3 - l1`` (Eq. (11)); +1 when C3 is above B3.
    * ``q``: the root of Eq. (12); -1 when F lies above the straight line through E and C3,
      +1 when below. (This holds because ``B + C = l6**2 - (2a + l7)**2 - (z - zc3)**2 < 0``,
      which the geometry guarantees with ``l6 < 2a + l7``.)

    Table 1's starred solution is ``AssemblyMode(+1, +1, -1)``.
    """

    m: int
    n: int
    q: int

    def __post_init__(self) -> None:
        _check_branches('AssemblyMode', ('m', 'n', 'q'), (self.m, self.n, self.q))

    @staticmethod
    def all() -> Tuple['AssemblyMode', ...]:
        """Return the 8 modes in the order of the paper's Table 1 (m, n: +1 first; q: -1 first)."""
        return _ASSEMBLY_MODES

    def as_dict(self) -> dict:
        """Return ``{'m': .., 'n': .., 'q': ..}``."""
        return {'m': self.m, 'n': self.n, 'q': self.q}


@dataclasses.dataclass(frozen=True, slots=True)
class WorkingMode:
    """Branches of the inverse kinematics (the paper's signs in Eqs. (15)-(17)), each +1 or -1.

    * ``u``: sign of ``y2 - (y + l3)`` (Eq. (15)); +1 when slider B2 is ahead of C2 along +y.
    * ``w``: sign of ``zc3 - zF`` (Eq. (17)); -1 when C3 is below F.
    * ``v``: sign of ``y3 - y`` (Eq. (16)); -1 when slider B3 is behind C3 along -y.

    Table 2's starred solution is ``WorkingMode(+1, -1, -1)``.
    """

    u: int
    w: int
    v: int

    def __post_init__(self) -> None:
        _check_branches('WorkingMode', ('u', 'w', 'v'), (self.u, self.w, self.v))

    @staticmethod
    def all() -> Tuple['WorkingMode', ...]:
        """Return the 8 modes in the order of the paper's Table 2 (u, w, v; +1 first)."""
        return _WORKING_MODES

    def as_dict(self) -> dict:
        """Return ``{'u': .., 'w': .., 'v': ..}``."""
        return {'u': self.u, 'w': self.w, 'v': self.v}


def _fast_constructor(cls):
    """Return ``make(a, b, c)`` building ``cls`` without validation (solver outputs only).

    The solvers' results are finite by construction (square roots of non-negative radicands,
    atan of a ratio with a non-zero denominator), so they skip __post_init__'s checks; the
    slot descriptors set the fields of the frozen instance directly.
    """
    setters = [cls.__dict__[field.name].__set__ for field in dataclasses.fields(cls)]
    first, second, third = setters
    new = object.__new__

    def make(a: float, b: float, c: float):
        instance = new(cls)
        first(instance, a)
        second(instance, b)
        third(instance, c)
        return instance
    return make


#: Pose(y, z, beta) / Joints(y1, y2, y3) of solver outputs, built without validation.
unchecked_pose = _fast_constructor(Pose)
unchecked_joints = _fast_constructor(Joints)

_ASSEMBLY_MODES = tuple(AssemblyMode(m, n, q)
                        for m, n, q in itertools.product((1, -1), (1, -1), (-1, 1)))
_WORKING_MODES = tuple(WorkingMode(u, w, v)
                       for u, w, v in itertools.product((1, -1), repeat=3))


@dataclasses.dataclass(frozen=True, slots=True)
class ForwardSolution:
    """One direct-kinematics branch; ``pose`` is None when not ``real`` (``reason`` says why)."""

    mode: AssemblyMode
    pose: Optional[Pose]
    real: bool
    reason: str = ''


@dataclasses.dataclass(frozen=True, slots=True)
class InverseSolution:
    """One inverse-kinematics branch; ``joints`` is None unless ``real`` (``reason`` says why)."""

    mode: WorkingMode
    joints: Optional[Joints]
    real: bool
    reason: str = ''


@dataclasses.dataclass(frozen=True, slots=True)
class SingularityMargins:
    """Distances of a configuration from each singularity; every field >= 0, 0 = singular.

    * ``serial_leg2`` [m] ``|y2 - (y + l3)|``: leg B2C2 vertical (g22 = 0), Fig. 7(A).
    * ``serial_leg3`` [m] ``|y - y3|``: leg B3C3 vertical (g33 = 0), Fig. 7(C).
    * ``serial_c3f`` [m] ``|zc3 - zF|``: C3 level with F (g33 = 0), Fig. 7(B).
    * ``parallel_leg2`` [m] ``|z - l1|``: E level with B2 (f22 = 0).
    * ``parallel_theta`` [rad] distance of the E-F-C3 angle theta from 0 or pi (f33 = 0),
      Section 6.
    * ``knee`` [m] distance of ``|z - l1|`` from 0 and from ``2 l2``: B1, C1, D aligned (not in
      the Jacobians; the paper says so).
    * ``stroke`` [m] smallest distance of a slider from its stroke ends (0 outside the stroke).
    * ``parallel_leg3`` [m] ``|zc3 - l1|``: C3 level with B3, leg B3C3 horizontal. Not in the
      paper's list: its Section 5 divides f31 and g33 by ``sqrt(l5**2 - (y - y3)**2) =
      |zc3 - l1|``, which hides it; clearing that denominator puts the factor ``zc3 - l1``
      into f33 (see :mod:`ppm_driver.kinematics.jacobians`). There the two ``n`` assembly modes
      meet and C3 can move vertically with all sliders locked. Defaults to ``inf`` so code
      written against the seven-field contract keeps working; singularity_margins always
      computes it.

    ``f11 = 2 l3`` is constant (chain A never meets a parallel singularity), so it has no field.
    """

    serial_leg2: float
    serial_leg3: float
    serial_c3f: float
    parallel_leg2: float
    parallel_theta: float
    knee: float
    stroke: float
    parallel_leg3: float = math.inf

    def __post_init__(self) -> None:
        for name in MARGIN_FIELDS:
            value = getattr(self, name)
            try:
                bad = not value >= 0.0
            except TypeError:
                bad = True
            if bad:
                raise InvalidInputError(
                    f'SingularityMargins.{name} must be a number >= 0, got {value!r}')

    def as_dict(self) -> dict:
        """Return ``{field name: value}`` in field order."""
        return {name: getattr(self, name) for name in MARGIN_FIELDS}

    @classmethod
    def from_mapping(cls, values: Mapping[str, float]) -> 'SingularityMargins':
        """Build from a mapping with every field name as a key (InvalidInputError otherwise)."""
        unknown = sorted(set(values) - set(MARGIN_FIELDS))
        missing = [name for name in MARGIN_FIELDS if name not in values]
        if unknown or missing:
            raise InvalidInputError(
                f'SingularityMargins: unknown fields {unknown}, missing fields {missing}')
        return cls(**{name: float(values[name]) for name in MARGIN_FIELDS})


#: Field names of SingularityMargins (and of each level of SingularityThresholds), in order.
MARGIN_FIELDS: Tuple[str, ...] = tuple(field.name
                                       for field in dataclasses.fields(SingularityMargins))

#: Fields of SingularityMargins measured in radians; every other field is a length in metres.
ANGLE_FIELDS = frozenset({'parallel_theta'})


@dataclasses.dataclass(frozen=True, slots=True)
class SingularityThresholds:
    """Two levels of minimum margins, each a SingularityMargins: ``warn`` >= ``reject`` > 0.

    A margin below its ``reject`` threshold is refused; below ``warn`` it is tolerated with a
    warning (the motion layer slows down). ``parallel_theta`` reject is 0.2 rad per Section 6.
    """

    warn: SingularityMargins
    reject: SingularityMargins

    def __post_init__(self) -> None:
        for name in MARGIN_FIELDS:
            warn, reject = getattr(self.warn, name), getattr(self.reject, name)
            if not (0.0 < reject <= warn and math.isfinite(warn)):
                raise InvalidInputError(
                    f'SingularityThresholds.{name}: need 0 < reject <= warn < inf, '
                    f'got reject={reject!r}, warn={warn!r}')

    def fields(self) -> Iterable[Tuple[str, float, float]]:
        """Yield ``(name, warn, reject)`` for every field."""
        for name in MARGIN_FIELDS:
            yield name, getattr(self.warn, name), getattr(self.reject, name)


#: Default thresholds (SI) used for any field a geometry file does not set.
DEFAULT_THRESHOLDS = SingularityThresholds(
    warn=SingularityMargins(serial_leg2=0.030, serial_leg3=0.030, serial_c3f=0.030,
                            parallel_leg2=0.030, parallel_theta=0.25, knee=0.030,
                            stroke=0.010, parallel_leg3=0.030),
    reject=SingularityMargins(serial_leg2=0.010, serial_leg3=0.010, serial_c3f=0.010,
                              parallel_leg2=0.010, parallel_theta=0.2, knee=0.010,
                              stroke=0.002, parallel_leg3=0.010))


@dataclasses.dataclass(frozen=True, slots=True)
class SingularityReport:
    """Result of classify().

    * ``level``: ``'ok'``, ``'warn'`` (some margin below its warn threshold) or ``'reject'``
      (some margin below its reject threshold).
    * ``nearest``: field with the smallest ``margin / reject threshold``.
    * ``ratio``: that smallest ratio (< 1 means rejected).
    * ``violations``: fields below their warn threshold (this includes rejected ones), nearest
      first.
    """

    level: str
    nearest: str
    ratio: float
    violations: Tuple[str, ...]
