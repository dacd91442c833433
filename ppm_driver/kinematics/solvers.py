"""Direct (Eqs. (9)-(12)) and inverse (Eqs. (14)-(17)) kinematics, scalar, in closed form.

Notation of the paper (Section 4), SI units: the chains A and B run on the rail at x = +a, the
loop II on the rail at x = -a; sliders at ``y1``, ``y2``, ``y3``; ``A1B1 = A2B2 = l1`` and
``A3B3 = h3`` (``Geometry.b3_height``; the paper has ``h3 = l1``, and so has every equation
below with h3 written for the l1 of Eqs. (11) and (16)).

* E = O' = (a, y1 + l3, z) is the platform reference point; D = (a, y1, z), C2 = (a, y1 + 2 l3, z).
* F = (a - l7 cos(beta), y, z + l7 sin(beta)) is the far end of the platform bar EF = l7.
* C3 = (-a, y, zc3) is the top of the parallelogram leg B3C3 = l5, B3 = (-a, y3, h3); C3F = l6.
* Chain A's knee (B1C1 = C1D = l2) needs ``|z - l1| <= 2 l2``; both solvers check it.

The sign of each square root is a branch: AssemblyMode (m, n, q) for the direct problem,
WorkingMode (u, w, v) for the inverse one; their geometric meaning is documented on those types.
The conventions are mutually consistent: solve_forward(solve_inverse(p, wm), am) == p whenever
``am`` is the assembly mode the configuration actually has (identify_modes finds both), and the
paper's Table 1 and Table 2 configuration is AssemblyMode(+1, +1, -1) / WorkingMode(+1, -1, -1).

The scalar solvers use the math module only (no numpy): solve_inverse is on the control path.
They do not check the slider strokes: that is the ``stroke`` singularity margin's job. They
refuse coordinates far outside the mechanism (``Geometry.coordinate_bound``, |beta| above one
turn) with InvalidInputError, where rounding would swallow the link lengths.

solve_inverse_checked is the inverse kinematics for targets: it also requires the configured
assembly mode to give the pose back (AssemblyModeError names the mode the pose would need).
"""

import math
from typing import TYPE_CHECKING, List, Optional, Tuple

from ppm_driver.kinematics.errors import AssemblyModeError, InvalidInputError, UnreachableError
from ppm_driver.kinematics.types import (AssemblyMode, ForwardSolution, InverseSolution,
                                         Joints, Pose, unchecked_joints, unchecked_pose,
                                         WorkingMode)

if TYPE_CHECKING:  # pragma: no cover
    from ppm_driver.kinematics.geometry import Geometry

#: [m] largest disagreement between given joints and pose accepted by identify_modes (the
#: paper's Tables give values rounded to 0.01 mm, which disagree by about 0.02 mm).
MODE_MATCH_TOLERANCE = 1e-4

#: [m] solve_inverse_checked: the pose that the configured assembly mode gives for the joints
#: must lie this close to the requested one (the largest of |dy|, |dz| and l7 |dbeta|, which
#: is how far F moves). 1 um is one count of the drives' encoders. Rounding of the closed
#: forms stays below 2e-8 m even at a double root (sqrt of a radicand rounded by eps l^2),
#: while the pose of another assembly branch lies twice its distance from the singularity
#: where the branches meet away: centimetres above the reject thresholds of the margins.
MODE_ROUND_TRIP_TOLERANCE = 1e-6

_sqrt = math.sqrt
_cos = math.cos
_sin = math.sin
_atan = math.atan


def _clamp(root: float, tolerance: float) -> float:
    """Return 0 for a radicand negative by no more than rounding (``tolerance``), else it."""
    return 0.0 if -tolerance <= root < 0.0 else root


def _mode_text(mode) -> str:
    return '(' + ', '.join(f'{key}={value:+d}' for key, value in mode.as_dict().items()) + ')'


# ---------------------------------------------------------------------------------------------
# Inverse kinematics, Eqs. (14)-(17)
# ---------------------------------------------------------------------------------------------

def _reason_leg2(k, dz: float) -> str:
    return (f'Eq. (15): |z - l1| = {abs(dz):.6g} m exceeds l4 = {k.l4:.6g} m '
            '(leg B2C2 cannot reach C2)')


def _reason_knee(k, dz: float) -> str:
    return (f'chain A: |z - l1| = {abs(dz):.6g} m exceeds 2*l2 = {k.two_l2:.6g} m '
            '(knee B1-C1-D cannot reach D)')


def _reason_c3f(k, h: float) -> str:
    return (f'Eq. (17): |2a - l7 cos(beta)| = {abs(h):.6g} m exceeds l6 = {k.l6:.6g} m '
            '(link C3F cannot reach the rail plane x = -a)')


def _reason_leg3(k, dc: float, w: int) -> str:
    return (f'Eq. (16): |zc3 - h3| = {abs(dc):.6g} m exceeds l5 = {k.l5:.6g} m for w = {w:+d} '
            '(leg B3C3 cannot reach C3)')


def solve_inverse(geometry: 'Geometry', pose: Pose,
                  mode: Optional[WorkingMode] = None) -> Joints:
    """Return the slider positions [m] of ``pose`` in working ``mode`` (None: the configured one).

    Eqs. (14)-(17). Raises UnreachableError naming the equation without a real root, and
    InvalidInputError for a non-Pose argument (a Pose is finite by construction).
    """
    if pose.__class__ is not Pose and not isinstance(pose, Pose):
        raise InvalidInputError(f'solve_inverse needs a Pose, got {pose!r}')
    k = geometry.constants
    try:
        if mode is None:
            u = k.u
            w = k.w
            v = k.v
        else:
            u = mode.u
            w = mode.w
            v = mode.v
        y = pose.y
        z = pose.z
        beta = pose.beta
    except AttributeError:
        raise InvalidInputError(f'solve_inverse needs a WorkingMode, got {mode!r}') from None
    bound = k.coordinate_bound
    if not (-bound <= y <= bound and -bound <= z <= bound
            and -k.beta_bound <= beta <= k.beta_bound):
        raise InvalidInputError(_far_outside(geometry, pose, ('y', 'z')))
    dz = z - k.l1
    root2 = k.l4sq - dz * dz
    if root2 < 0.0 or dz * dz > k.knee_sq:
        if root2 < -k.l4sq_eps or dz * dz > k.knee_sq:
            reason = _reason_leg2(k, dz) if root2 < 0.0 else _reason_knee(k, dz)
            raise UnreachableError(_unreachable_inverse(u, w, v, reason))
        root2 = 0.0
    cb = _cos(beta)
    h = k.two_a - k.l7 * cb
    root6 = k.l6sq - h * h
    if root6 < 0.0:
        if root6 < -k.l6sq_eps:
            raise UnreachableError(_unreachable_inverse(u, w, v, _reason_c3f(k, h)))
        root6 = 0.0
    zc3 = z + k.l7 * _sin(beta) + w * _sqrt(root6)                         # Eq. (17)
    dc = zc3 - k.b3_height
    root5 = k.l5sq - dc * dc
    if root5 < 0.0:
        if root5 < -k.l5sq_eps:
            raise UnreachableError(_unreachable_inverse(u, w, v, _reason_leg3(k, dc, w)))
        root5 = 0.0
    return unchecked_joints(y - k.l3,                                      # Eq. (14)
                            y + k.l3 + u * _sqrt(root2),                   # Eq. (15)
                            y + v * _sqrt(root5))                          # Eq. (16)


def _unreachable_inverse(u: int, w: int, v: int, reason: str) -> str:
    return f'no real inverse solution in working mode (u={u:+d}, w={w:+d}, v={v:+d}): {reason}'


def _far_outside(geometry: 'Geometry', value, names: Tuple[str, ...]) -> str:
    """Return why ``value`` (a Pose or Joints) is refused as far outside the mechanism."""
    k = geometry.constants
    angle = ' and |beta| at most one turn (2 pi rad)' if isinstance(value, Pose) else ''
    return (f'{value} is far outside the workspace of geometry {geometry.name!r}: '
            f'|{"|, |".join(names)}| must be at most {k.coordinate_bound:g} m '
            f'(Geometry.coordinate_bound, far beyond any configuration){angle}')


def solve_inverse_all(geometry: 'Geometry', pose: Pose) -> List[InverseSolution]:
    """Return the 8 working modes of ``pose`` in Table 2's order, each marked real or not."""
    if not isinstance(pose, Pose):
        raise InvalidInputError(f'solve_inverse_all needs a Pose, got {pose!r}')
    k = geometry.constants
    y, z, beta = pose.y, pose.z, pose.beta
    if not (abs(y) <= k.coordinate_bound and abs(z) <= k.coordinate_bound
            and abs(beta) <= k.beta_bound):
        raise InvalidInputError(_far_outside(geometry, pose, ('y', 'z')))
    dz = z - k.l1
    root2 = _clamp(k.l4sq - dz * dz, k.l4sq_eps)
    leg2_reason = ''
    if root2 < 0.0:
        leg2_reason = _reason_leg2(k, dz)
    elif dz * dz > k.knee_sq:
        leg2_reason = _reason_knee(k, dz)
    h = k.two_a - k.l7 * _cos(beta)
    root6 = _clamp(k.l6sq - h * h, k.l6sq_eps)
    z_f = z + k.l7 * _sin(beta)
    solutions = []
    for mode in WorkingMode.all():
        reason = leg2_reason
        if not reason and root6 < 0.0:
            reason = _reason_c3f(k, h)
        if not reason:
            dc = z_f + mode.w * _sqrt(root6) - k.b3_height
            root5 = _clamp(k.l5sq - dc * dc, k.l5sq_eps)
            if root5 < 0.0:
                reason = _reason_leg3(k, dc, mode.w)
        if reason:
            solutions.append(InverseSolution(mode, None, False, reason))
            continue
        joints = unchecked_joints(y - k.l3, y + k.l3 + mode.u * _sqrt(root2),
                                  y + mode.v * _sqrt(root5))
        solutions.append(InverseSolution(mode, joints, True))
    return solutions


# ---------------------------------------------------------------------------------------------
# Direct kinematics, Eqs. (9)-(12)
# ---------------------------------------------------------------------------------------------

def _reason_fk_leg2(k, e2: float) -> str:
    return (f'Eq. (10): |y1 + 2 l3 - y2| = {abs(e2):.6g} m exceeds l4 = {k.l4:.6g} m '
            '(leg B2C2 cannot reach C2)')


def _reason_fk_leg3(k, e3: float) -> str:
    return (f'Eq. (11): |y - y3| = {abs(e3):.6g} m exceeds l5 = {k.l5:.6g} m '
            '(leg B3C3 cannot reach C3)')


def _reason_fk_c3f(discriminant: float, m: int, n: int) -> str:
    return (f'Eq. (12): A^2 + B^2 - C^2 = {discriminant:.6g} m^4 < 0 for m = {m:+d}, '
            f'n = {n:+d} (link C3F = l6 cannot close the loop)')


def _beta_roots(k, dz: float) -> Tuple[float, float, float]:
    """Return ``(A, B + C, A^2 + B^2 - C^2)`` of Eq. (12) for ``dz = z - zc3``."""
    a_coef = 2.0 * dz * k.l7
    c_coef = k.fk_c0 - dz * dz
    return a_coef, k.fk_b + c_coef, a_coef * a_coef + k.fk_b_sq - c_coef * c_coef


def solve_forward(geometry: 'Geometry', joints: Joints,
                  mode: Optional[AssemblyMode] = None) -> Pose:
    """Return the platform pose of ``joints`` in assembly ``mode`` (None: the configured one).

    Eqs. (9)-(12); beta is in (-pi, pi). Raises UnreachableError naming the equation without
    a real root, and InvalidInputError for a non-Joints argument (Joints are finite by
    construction).
    """
    if joints.__class__ is not Joints and not isinstance(joints, Joints):
        raise InvalidInputError(f'solve_forward needs Joints, got {joints!r}')
    k = geometry.constants
    try:
        if mode is None:
            m = k.m
            n = k.n
            q = k.q
        else:
            m = mode.m
            n = mode.n
            q = mode.q
        y1 = joints.y1
        y2 = joints.y2
        y3 = joints.y3
    except AttributeError:
        raise InvalidInputError(f'solve_forward needs an AssemblyMode, got {mode!r}') from None
    bound = k.coordinate_bound
    if not (-bound <= y1 <= bound and -bound <= y2 <= bound and -bound <= y3 <= bound):
        raise InvalidInputError(_far_outside(geometry, joints, ('y1', 'y2', 'y3')))
    y = y1 + k.l3                                                          # Eq. (9)
    e2 = y1 + k.two_l3 - y2
    root2 = k.l4sq - e2 * e2
    if root2 < 0.0 or root2 > k.knee_sq:
        if root2 < -k.l4sq_eps:
            raise UnreachableError(_unreachable_forward(m, n, q, _reason_fk_leg2(k, e2)))
        if root2 > k.knee_sq:
            raise UnreachableError(_unreachable_forward(m, n, q,
                                                        _reason_knee(k, _sqrt(root2))))
        root2 = 0.0
    z = k.l1 + m * _sqrt(root2)                                            # Eq. (10)
    e3 = y - y3
    root5 = k.l5sq - e3 * e3
    if root5 < 0.0:
        if root5 < -k.l5sq_eps:
            raise UnreachableError(_unreachable_forward(m, n, q, _reason_fk_leg3(k, e3)))
        root5 = 0.0
    zc3 = k.b3_height + n * _sqrt(root5)                                   # Eq. (11)
    a_coef, denominator, discriminant = _beta_roots(k, z - zc3)
    if discriminant < 0.0:
        if discriminant < -k.disc_eps:
            raise UnreachableError(_unreachable_forward(m, n, q,
                                                        _reason_fk_c3f(discriminant, m, n)))
        discriminant = 0.0
    beta = 2.0 * _atan((a_coef + q * _sqrt(discriminant)) / denominator)   # Eq. (12)
    return unchecked_pose(y, z, beta)


def _unreachable_forward(m: int, n: int, q: int, reason: str) -> str:
    return f'no real direct solution in assembly mode (m={m:+d}, n={n:+d}, q={q:+d}): {reason}'


def solve_forward_all(geometry: 'Geometry', joints: Joints) -> List[ForwardSolution]:
    """Return the 8 assembly modes of ``joints`` in Table 1's order, each marked real or not."""
    if not isinstance(joints, Joints):
        raise InvalidInputError(f'solve_forward_all needs Joints, got {joints!r}')
    k = geometry.constants
    if not max(abs(joints.y1), abs(joints.y2), abs(joints.y3)) <= k.coordinate_bound:
        raise InvalidInputError(_far_outside(geometry, joints, ('y1', 'y2', 'y3')))
    y = joints.y1 + k.l3
    e2 = joints.y1 + k.two_l3 - joints.y2
    root2 = _clamp(k.l4sq - e2 * e2, k.l4sq_eps)
    e3 = y - joints.y3
    root5 = _clamp(k.l5sq - e3 * e3, k.l5sq_eps)
    common = ''
    if root2 < 0.0:
        common = _reason_fk_leg2(k, e2)
    elif root2 > k.knee_sq:
        common = _reason_knee(k, _sqrt(root2))
    elif root5 < 0.0:
        common = _reason_fk_leg3(k, e3)
    solutions = []
    for mode in AssemblyMode.all():
        if common:
            solutions.append(ForwardSolution(mode, None, False, common))
            continue
        z = k.l1 + mode.m * _sqrt(root2)
        zc3 = k.b3_height + mode.n * _sqrt(root5)
        a_coef, denominator, discriminant = _beta_roots(k, z - zc3)
        discriminant = _clamp(discriminant, k.disc_eps)
        if discriminant < 0.0:
            solutions.append(ForwardSolution(
                mode, None, False, _reason_fk_c3f(discriminant, mode.m, mode.n)))
            continue
        beta = 2.0 * _atan((a_coef + mode.q * _sqrt(discriminant)) / denominator)
        solutions.append(ForwardSolution(mode, unchecked_pose(y, z, beta), True))
    return solutions


# ---------------------------------------------------------------------------------------------
# Inverse kinematics of targets: both configured modes
# ---------------------------------------------------------------------------------------------

def pose_distance(geometry: 'Geometry', first: Pose, second: Pose) -> float:
    """Return max(|dy|, |dz|, l7 |dbeta|) [m] between two poses (beta compared modulo 2 pi)."""
    return max(abs(first.y - second.y), abs(first.z - second.z),
               geometry.constants.l7 * abs(_wrap_angle(first.beta - second.beta)))


def solve_inverse_checked(geometry: 'Geometry', pose: Pose) -> Joints:
    """Return the joints [m] of ``pose`` in the configured modes, or raise.

    Inverse kinematics in the configured working mode (Eqs. (14)-(17)), then direct kinematics
    of those joints in the configured assembly mode (Eqs. (9)-(12)) must give ``pose`` back to
    MODE_ROUND_TRIP_TOLERANCE: only then do the joints put the platform at ``pose``. Raises
    UnreachableError when the working mode has no real solution, and AssemblyModeError (an
    UnreachableError) naming the assembly mode the pose would need otherwise.
    """
    joints = solve_inverse(geometry, pose)
    try:
        back = solve_forward(geometry, joints)
    except UnreachableError as error:
        why = f'for which that mode has no real solution ({error})'
    else:
        if pose_distance(geometry, back, pose) <= MODE_ROUND_TRIP_TOLERANCE:
            return joints
        why = f'which that mode puts at {back}'
    required = None
    for solution in solve_forward_all(geometry, joints):
        if solution.real and \
                pose_distance(geometry, solution.pose, pose) <= MODE_ROUND_TRIP_TOLERANCE:
            required = solution.mode
            break
    need = (f'the pose needs assembly mode {_mode_text(required)}' if required is not None
            else 'no assembly mode gives the pose back')
    raise AssemblyModeError(
        f'{pose} is not in the configured assembly mode {_mode_text(geometry.assembly_mode)}: '
        f'working mode {_mode_text(geometry.working_mode)} gives joints {joints}, {why}; '
        f'{need}', required)


# ---------------------------------------------------------------------------------------------
# Mode identification
# ---------------------------------------------------------------------------------------------

def _wrap_angle(angle: float) -> float:
    return math.remainder(angle, 2.0 * math.pi)


def identify_modes(geometry: 'Geometry', joints: Joints, pose: Pose,
                   tolerance: float = MODE_MATCH_TOLERANCE) -> Tuple[AssemblyMode, WorkingMode]:
    """Return the assembly and working modes of a configuration given by its joints and pose.

    The assembly mode is the direct-kinematics branch that maps ``joints`` closest to ``pose``
    (distance: the largest of |dy|, |dz| and l7 |dbeta|, in metres); the working mode is the
    inverse branch that maps ``pose`` closest to ``joints`` (largest slider difference). At a
    singularity two branches coincide and the first in table order is returned. Raises
    InvalidInputError when joints and pose disagree by more than ``tolerance`` [m] in every
    branch (they are not one configuration of this geometry).
    """
    if not isinstance(joints, Joints) or not isinstance(pose, Pose):
        raise InvalidInputError(
            f'identify_modes needs Joints and a Pose, got {joints!r} and {pose!r}')
    l7 = geometry.constants.l7
    best_assembly, assembly_distance = None, math.inf
    for solution in solve_forward_all(geometry, joints):
        if solution.real:
            found = solution.pose
            distance = max(abs(found.y - pose.y), abs(found.z - pose.z),
                           l7 * abs(_wrap_angle(found.beta - pose.beta)))
            if distance < assembly_distance:
                best_assembly, assembly_distance = solution.mode, distance
    best_working, working_distance = None, math.inf
    for solution in solve_inverse_all(geometry, pose):
        if solution.real:
            found = solution.joints
            distance = max(abs(found.y1 - joints.y1), abs(found.y2 - joints.y2),
                           abs(found.y3 - joints.y3))
            if distance < working_distance:
                best_working, working_distance = solution.mode, distance
    if assembly_distance > tolerance or working_distance > tolerance:
        raise InvalidInputError(
            f'{joints} and {pose} are not one configuration of geometry {geometry.name!r}: '
            f'nearest direct solution {_mode_text(best_assembly) if best_assembly else "none"} '
            f'is {assembly_distance:.3g} m away, nearest inverse solution '
            f'{_mode_text(best_working) if best_working else "none"} is '
            f'{working_distance:.3g} m away (tolerance {tolerance:.3g} m)')
    return best_assembly, best_working
