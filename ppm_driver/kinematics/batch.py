"""Vectorised direct and inverse kinematics over numpy arrays (same equations as solvers.py).

Inputs are float arrays of shape (N, 3) in SI units: poses ``[y, z, beta]``, joints
``[y1, y2, y3]``. Every function returns the solutions and a boolean ``valid`` mask; rows
without a real solution in a mode are NaN. Non-finite inputs raise InvalidInputError (naming
the first bad row), so NaN in an output always means "no real solution". Rows far outside the
mechanism (beyond ``Geometry.coordinate_bound``, or |beta| above one turn), which the scalar
solvers refuse with InvalidInputError, have no solution here: the mechanism cannot be there.
"""

from typing import TYPE_CHECKING, Optional, Tuple

import numpy as np

from ppm_driver.kinematics.errors import InvalidInputError
from ppm_driver.kinematics.types import AssemblyMode, WorkingMode

if TYPE_CHECKING:  # pragma: no cover
    from ppm_driver.kinematics.geometry import Geometry


def _rows(name: str, values) -> np.ndarray:
    """Return ``values`` as a C-contiguous float64 array (N, 3), all finite."""
    try:
        array = np.ascontiguousarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} must be a numeric array of shape (N, 3)') from None
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidInputError(f'{name} must have shape (N, 3), got {array.shape}')
    finite = np.isfinite(array)
    if not finite.all():
        row = int(np.flatnonzero(~finite.all(axis=1))[0])
        raise InvalidInputError(f'{name} row {row} is not finite: {array[row].tolist()}')
    return array


def _inside(geometry: 'Geometry', array: np.ndarray,
            poses: bool) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """Return ``(array, inside)``: rows beyond the solvers' bounds zeroed, and their mask.

    ``inside`` is None when every row is inside (the common case: no copy is made).
    """
    k = geometry.constants
    bound = k.coordinate_bound
    smallest = min(bound, k.beta_bound) if poses else bound
    if len(array) == 0 or (array.max() <= smallest and array.min() >= -smallest):
        return array, None                  # flat reductions: the fast, common case
    limit = np.array((bound, bound, k.beta_bound if poses else bound))
    inside = np.all(np.abs(array) <= limit, axis=1)
    if inside.all():
        return array, None
    return np.where(inside[:, None], array, 0.0), inside


def _signs(mode, names: Tuple[str, str, str], default) -> Tuple[float, float, float]:
    chosen = default if mode is None else mode
    try:
        return tuple(float(getattr(chosen, name)) for name in names)
    except AttributeError:
        raise InvalidInputError(f'mode must be a {type(default).__name__}, '
                                f'got {mode!r}') from None


def solve_inverse_batch(geometry: 'Geometry', poses,
                        mode: Optional[WorkingMode] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Eqs. (14)-(17) for every row of ``poses`` (N, 3) in one working mode (None: configured).

    Returns ``(joints (N, 3), valid (N,))``; invalid rows are NaN.
    """
    poses, inside = _inside(geometry, _rows('poses', poses), poses=True)
    k = geometry.constants
    u, w, v = _signs(mode, ('u', 'w', 'v'), geometry.working_mode)
    y, z, beta = poses[:, 0], poses[:, 1], poses[:, 2]
    joints = np.empty_like(poses)
    with np.errstate(invalid='ignore'):
        dz = z - k.l1
        np.multiply(dz, dz, out=dz)                                  # (z - l1)^2
        valid = dz <= min(k.l4sq + k.l4sq_eps, k.knee_sq)
        root2 = np.subtract(k.l4sq, dz, out=dz)
        np.maximum(root2, 0.0, out=root2)
        np.sqrt(root2, out=root2)
        h = np.cos(beta)
        h *= -k.l7
        h += k.two_a                                                 # 2a - l7 cos(beta)
        np.multiply(h, h, out=h)
        root6 = np.subtract(k.l6sq, h, out=h)
        valid &= root6 >= -k.l6sq_eps
        np.maximum(root6, 0.0, out=root6)
        np.sqrt(root6, out=root6)
        if w < 0:
            np.negative(root6, out=root6)
        z_c3 = np.sin(beta)
        z_c3 *= k.l7
        z_c3 += z
        z_c3 += root6                                                # Eq. (17), minus h3 below
        z_c3 -= k.b3_height
        np.multiply(z_c3, z_c3, out=z_c3)
        root5 = np.subtract(k.l5sq, z_c3, out=z_c3)
        valid &= root5 >= -k.l5sq_eps
        np.maximum(root5, 0.0, out=root5)
        np.sqrt(root5, out=root5)
        np.subtract(y, k.l3, out=joints[:, 0])                       # Eq. (14)
        root2 *= u
        root2 += k.l3
        np.add(y, root2, out=joints[:, 1])                           # Eq. (15)
        root5 *= v
        np.add(y, root5, out=joints[:, 2])                           # Eq. (16)
    if inside is not None:
        valid &= inside
    joints[~valid] = np.nan
    return joints, valid


def solve_inverse_batch_all(geometry: 'Geometry', poses) -> Tuple[np.ndarray, np.ndarray]:
    """All 8 working modes for every row of ``poses`` (N, 3).

    Returns ``(joints (N, 8, 3), valid (N, 8))``, modes in WorkingMode.all() order (Table 2:
    index = 4 [u = -1] + 2 [w = -1] + [v = -1]).
    """
    poses, inside = _inside(geometry, _rows('poses', poses), poses=True)
    k = geometry.constants
    y, z, beta = (np.ascontiguousarray(column) for column in poses.T)
    count = len(poses)
    joints = np.empty((count, 8, 3))
    valid = np.empty((count, 8), dtype=bool)
    by_mode = joints.reshape(count, 2, 2, 2, 3)          # [row, u, w, v, joint]
    valid_by_mode = valid.reshape(count, 2, 2, 2)
    dz = z - k.l1
    dz *= dz
    ok = dz <= min(k.l4sq + k.l4sq_eps, k.knee_sq)
    root2 = np.sqrt(np.maximum(k.l4sq - dz, 0.0, out=dz), out=dz)
    h = k.two_a - k.l7 * np.cos(beta)
    root6 = k.l6sq - h * h
    ok &= root6 >= -k.l6sq_eps
    root6 = np.sqrt(np.maximum(root6, 0.0, out=root6), out=root6)
    z_f = z + k.l7 * np.sin(beta)
    by_mode[..., 0] = (y - k.l3)[:, None, None, None]                            # Eq. (14)
    centre = y + k.l3
    by_mode[:, 0, :, :, 1] = (centre + root2)[:, None, None]                      # Eq. (15)
    by_mode[:, 1, :, :, 1] = (centre - root2)[:, None, None]
    for index, w in enumerate((1.0, -1.0)):
        dc = z_f + w * root6                                                     # Eq. (17)
        dc -= k.b3_height
        dc *= dc
        root5 = k.l5sq - dc
        valid_by_mode[:, :, index, :] = (ok & (root5 >= -k.l5sq_eps))[:, None, None]
        root5 = np.sqrt(np.maximum(root5, 0.0, out=root5), out=root5)
        by_mode[:, :, index, 0, 2] = (y + root5)[:, None]                         # Eq. (16)
        by_mode[:, :, index, 1, 2] = (y - root5)[:, None]
    if inside is not None:
        valid &= inside[:, None]
    np.copyto(joints, np.nan, where=~valid[..., None])
    return joints, valid


def _beta(k, dz: np.ndarray, q: float) -> Tuple[np.ndarray, np.ndarray]:
    """Eq. (12) for ``dz = z - zc3``: return ``(beta, discriminant >= 0)``."""
    a_coef = (2.0 * k.l7) * dz
    c_coef = k.fk_c0 - dz * dz
    discriminant = a_coef * a_coef + k.fk_b_sq - c_coef * c_coef
    ok = discriminant >= -k.disc_eps
    root = np.sqrt(np.maximum(discriminant, 0.0))
    root *= q
    root += a_coef
    root /= c_coef + k.fk_b
    np.arctan(root, out=root)
    root *= 2.0
    return root, ok


def solve_forward_batch(geometry: 'Geometry', joints,
                        mode: Optional[AssemblyMode] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Eqs. (9)-(12) for every row of ``joints`` (N, 3) in one assembly mode (None: configured).

    Returns ``(poses (N, 3), valid (N,))``; invalid rows are NaN.
    """
    joints, inside = _inside(geometry, _rows('joints', joints), poses=False)
    k = geometry.constants
    m, n, q = _signs(mode, ('m', 'n', 'q'), geometry.assembly_mode)
    y1, y2, y3 = joints[:, 0], joints[:, 1], joints[:, 2]
    poses = np.empty_like(joints)
    with np.errstate(invalid='ignore'):
        y = np.add(y1, k.l3, out=poses[:, 0])                        # Eq. (9)
        e2 = y1 + k.two_l3 - y2
        root2 = k.l4sq - e2 * e2
        valid = (root2 >= -k.l4sq_eps) & (root2 <= k.knee_sq)
        z = k.l1 + m * np.sqrt(np.maximum(root2, 0.0))               # Eq. (10)
        e3 = y - y3
        root5 = k.l5sq - e3 * e3
        valid &= root5 >= -k.l5sq_eps
        z_c3 = k.b3_height + n * np.sqrt(np.maximum(root5, 0.0))     # Eq. (11)
        beta, ok = _beta(k, z - z_c3, q)                             # Eq. (12)
    valid &= ok
    if inside is not None:
        valid &= inside
    poses[:, 1] = z
    poses[:, 2] = beta
    poses[~valid] = np.nan
    return poses, valid


def solve_forward_batch_all(geometry: 'Geometry', joints) -> Tuple[np.ndarray, np.ndarray]:
    """All 8 assembly modes for every row of ``joints`` (N, 3).

    Returns ``(poses (N, 8, 3), valid (N, 8))``, modes in AssemblyMode.all() order (Table 1:
    index = 4 [m = -1] + 2 [n = -1] + [q = +1]).
    """
    joints, inside = _inside(geometry, _rows('joints', joints), poses=False)
    k = geometry.constants
    y1, y2, y3 = (np.ascontiguousarray(column) for column in joints.T)
    count = len(joints)
    poses = np.empty((count, 8, 3))
    valid = np.empty((count, 8), dtype=bool)
    by_mode = poses.reshape(count, 2, 2, 2, 3)           # [row, m, n, q, coordinate]
    valid_by_mode = valid.reshape(count, 2, 2, 2)
    y = y1 + k.l3                                                                # Eq. (9)
    by_mode[..., 0] = y[:, None, None, None]
    e2 = y1 + k.two_l3 - y2
    root2 = k.l4sq - e2 * e2
    ok = (root2 >= -k.l4sq_eps) & (root2 <= k.knee_sq)
    root2 = np.sqrt(np.maximum(root2, 0.0, out=root2), out=root2)
    e3 = y - y3
    root5 = k.l5sq - e3 * e3
    ok &= root5 >= -k.l5sq_eps
    root5 = np.sqrt(np.maximum(root5, 0.0, out=root5), out=root5)
    for m_index, m in enumerate((1.0, -1.0)):
        z = k.l1 + m * root2                                                     # Eq. (10)
        by_mode[:, m_index, :, :, 1] = z[:, None, None]
        for n_index, n in enumerate((1.0, -1.0)):
            dz = z - (k.b3_height + n * root5)                                   # Eq. (11)
            for q_index, q in enumerate((-1.0, 1.0)):
                beta, ok_beta = _beta(k, dz, q)                                  # Eq. (12)
                by_mode[:, m_index, n_index, q_index, 2] = beta
                valid_by_mode[:, m_index, n_index, q_index] = ok & ok_beta
    if inside is not None:
        valid &= inside[:, None]
    np.copyto(poses, np.nan, where=~valid[..., None])
    return poses, valid
