"""Reachable, singularity-free workspace in the configured modes, and its map as a PNG.

A pose counts as *usable* when the inverse kinematics has a real solution in the configured
working mode, the direct kinematics in the configured assembly mode maps those joints back onto
the pose (the configuration is in the configured assembly mode, so the robot gets there without
crossing a singularity), and no margin is below its reject threshold (strokes included).
matplotlib is imported only inside render_workspace_map (Agg canvas, no display needed).
"""

import dataclasses
import pathlib
from typing import TYPE_CHECKING, Dict, List, Sequence, Tuple

import numpy as np

from ppm_driver.kinematics.batch import solve_forward_batch, solve_inverse_batch
from ppm_driver.kinematics.errors import InvalidInputError
from ppm_driver.kinematics.singularities import classify_batch, singularity_margins_batch
from ppm_driver.kinematics.types import MARGIN_FIELDS

if TYPE_CHECKING:  # pragma: no cover
    from ppm_driver.kinematics.geometry import Geometry

#: [m] and [rad]: FK(IK(p)) must return p to this accuracy for p to be in the assembly mode.
SAME_MODE_TOLERANCE = 1e-9

LEVEL_OK, LEVEL_WARN, LEVEL_REJECT, LEVEL_UNREACHABLE = 0, 1, 2, 3


@dataclasses.dataclass(frozen=True)
class PoseEvaluation:
    """Per-pose result of evaluate_poses (arrays of length N).

    ``level``: 0 ok, 1 warn, 2 reject, 3 not reachable in the configured modes. ``ratio`` is the
    smallest margin / reject threshold (NaN when unreachable); ``nearest`` the index into
    MARGIN_FIELDS of the field giving it (-1 when unreachable).
    """

    joints: np.ndarray
    level: np.ndarray
    ratio: np.ndarray
    nearest: np.ndarray
    margins: Dict[str, np.ndarray]

    @property
    def usable(self) -> np.ndarray:
        """Return the mask of poses that are reachable and not rejected."""
        return self.level <= LEVEL_WARN


def evaluate_poses(geometry: 'Geometry', poses: np.ndarray) -> PoseEvaluation:
    """Classify every pose (N, 3) in the configured modes (see the module docstring)."""
    poses = np.asarray(poses, dtype=float)
    joints, valid = solve_inverse_batch(geometry, poses)
    back, back_valid = solve_forward_batch(geometry, np.where(valid[:, None], joints, 0.0))
    error = np.abs(back - poses)
    error[:, 2] = np.abs(np.remainder(back[:, 2] - poses[:, 2] + np.pi, 2 * np.pi) - np.pi)
    same_mode = valid & back_valid & np.all(error < SAME_MODE_TOLERANCE, axis=1)
    joints = np.where(same_mode[:, None], joints, np.nan)
    margins = singularity_margins_batch(geometry, joints, poses)
    level, ratio = classify_batch(margins, geometry.thresholds)
    level = np.where(same_mode, level, LEVEL_UNREACHABLE).astype(np.int8)
    ratios = np.column_stack([margins[name] / getattr(geometry.thresholds.reject, name)
                              for name in MARGIN_FIELDS])
    nearest = np.full(len(poses), -1)
    nearest[same_mode] = np.argmin(ratios[same_mode], axis=1)
    return PoseEvaluation(joints, level, np.where(same_mode, ratio, np.nan), nearest, margins)


def workspace_extent(geometry: 'Geometry') -> Tuple[Tuple[float, float], Tuple[float, float]]:
    """Return the (y, z) box [m] that can contain usable poses in the configured modes.

    y follows slider 1 (Eq. (14): y = y1 + l3); z lies on the configured side of l1 within the
    reach of chain A's knee and leg B2C2.
    """
    k = geometry.constants
    lower, upper = geometry.joint_limits[0]
    reach = min(k.l4, k.two_l2)
    z_range = (k.l1, k.l1 + reach) if k.m > 0 else (k.l1 - reach, k.l1)
    return (lower + k.l3, upper + k.l3), z_range


@dataclasses.dataclass(frozen=True)
class WorkspaceSlice:
    """One beta slice of the workspace map: a grid over (y, z) [m]."""

    beta: float
    y: np.ndarray
    z: np.ndarray
    level: np.ndarray          # (len(z), len(y))
    ratio: np.ndarray          # (len(z), len(y)), NaN where not usable

    @property
    def usable_fraction(self) -> float:
        """Return the fraction of the grid that is usable (reachable and not rejected)."""
        return float(np.mean(self.level <= LEVEL_WARN))


def workspace_slices(geometry: 'Geometry', betas: Sequence[float],
                     resolution: int = 200) -> List[WorkspaceSlice]:
    """Evaluate a resolution x resolution (y, z) grid for each beta [rad]."""
    if not 10 <= int(resolution) <= 2000:
        raise InvalidInputError(f'resolution must be 10..2000, got {resolution!r}')
    (y_low, y_high), (z_low, z_high) = workspace_extent(geometry)
    ys = np.linspace(y_low, y_high, int(resolution))
    zs = np.linspace(z_low, z_high, int(resolution))
    grid_y, grid_z = np.meshgrid(ys, zs)
    slices = []
    for beta in betas:
        beta = float(beta)
        if not np.isfinite(beta):
            raise InvalidInputError(f'beta must be finite, got {beta!r}')
        poses = np.column_stack([grid_y.ravel(), grid_z.ravel(), np.full(grid_y.size, beta)])
        evaluation = evaluate_poses(geometry, poses)
        ratio = np.where(evaluation.usable, evaluation.ratio, np.nan)
        slices.append(WorkspaceSlice(beta, ys, zs, evaluation.level.reshape(grid_y.shape),
                                     ratio.reshape(grid_y.shape)))
    return slices


def render_workspace_map(geometry: 'Geometry', betas: Sequence[float], out: str,
                         units: str = 'm', resolution: int = 200) -> List[WorkspaceSlice]:
    """Write a PNG of the usable (y, z) region for each beta slice, coloured by margin.

    Colour: the smallest margin divided by its reject threshold (1 = at the reject limit, log
    scale, capped at 20); grey is unreachable or rejected; a dashed line bounds the warn
    band. Named poses lying on a slice
    are marked. ``units`` ('m' or 'mm') sets the axes. Returns the evaluated slices.
    """
    if units not in ('m', 'mm'):
        raise InvalidInputError(f"units must be 'm' or 'mm', got {units!r}")
    if not betas:
        raise InvalidInputError('need at least one beta')
    slices = workspace_slices(geometry, betas, resolution)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    scale = 1e3 if units == 'mm' else 1.0
    columns = min(3, len(slices))
    rows = (len(slices) + columns - 1) // columns
    figure = Figure(figsize=(5.5 * columns, 4.5 * rows), dpi=100, layout='constrained')
    FigureCanvasAgg(figure)     # render with Agg, without touching pyplot's global backend
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    norm = LogNorm(vmin=1.0, vmax=20.0)
    image = None
    for axis, piece in zip(axes, slices):
        shown = np.clip(piece.ratio, 1.0, 20.0)
        image = axis.pcolormesh(piece.y * scale, piece.z * scale, shown, norm=norm,
                                cmap='viridis', shading='auto')
        if (piece.level == LEVEL_WARN).any() and (piece.level == LEVEL_OK).any():
            axis.contour(piece.y * scale, piece.z * scale,
                         (piece.level == LEVEL_OK).astype(float), levels=[0.5],
                         colors='white', linestyles='dashed', linewidths=0.8)
        for name, pose in geometry.named_poses.items():
            if abs(pose.beta - piece.beta) < 1e-9:
                axis.plot(pose.y * scale, pose.z * scale, 'r+', markersize=10)
                axis.annotate(name, (pose.y * scale, pose.z * scale), color='red',
                              fontsize=8, xytext=(4, 4), textcoords='offset points')
        axis.set_title(f'beta = {piece.beta:.4g} rad ({np.degrees(piece.beta):.1f} deg), '
                       f'{100 * piece.usable_fraction:.0f}% usable', fontsize=9)
        axis.set_xlabel(f'y [{units}]')
        axis.set_ylabel(f'z [{units}]')
        axis.set_facecolor('0.85')             # grey: unreachable or rejected
    for axis in axes[len(slices):]:
        axis.set_visible(False)
    figure.colorbar(image, ax=list(axes[:len(slices)]),
                    label='smallest margin / reject threshold')
    figure.suptitle(f'{geometry.name}: usable workspace in modes '
                    f'{geometry.assembly_mode.as_dict()} / {geometry.working_mode.as_dict()}')
    path = pathlib.Path(out)
    figure.savefig(path, format='png')
    return slices
