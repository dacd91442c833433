"""Where the sliders may go: the geometry's strokes intersected with the drives' limits."""

import dataclasses
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from ppm_driver.kinematics import Geometry
from ppm_driver.motion.errors import MotionConfigError

POSITION_TOLERANCE = 1e-9     # m of slack on the joint position limits
JOINT_NAMES = ('y1', 'y2', 'y3')
STROKE = 'stroke of the geometry'
SOFTWARE_LIMIT = "drives' software limit"


@dataclasses.dataclass(frozen=True)
class PositionLimits:
    """Per-slider position limits [m] and where each bound comes from.

    ``lower``/``upper`` are arrays (3,); ``sources`` names each bound (lower, upper) per
    slider: ``STROKE`` (the geometry's joint_limits) or ``SOFTWARE_LIMIT`` (the drives').
    """

    lower: np.ndarray
    upper: np.ndarray
    sources: Tuple[Tuple[str, str], ...]

    @classmethod
    def of(cls, geometry: Geometry, software_limits: Optional[Sequence[Sequence[float]]] = None,
           ) -> 'PositionLimits':
        """Intersect the geometry's strokes with optional (lower, upper) software limits [m].

        Raises :class:`MotionConfigError` for malformed software limits or an empty
        intersection.
        """
        strokes = [tuple(map(float, pair)) for pair in geometry.joint_limits]
        if software_limits is None:
            return cls(np.array([lo for lo, _ in strokes]), np.array([hi for _, hi in strokes]),
                       ((STROKE, STROKE),) * 3)
        try:
            pairs = [tuple(float(value) for value in pair) for pair in software_limits]
        except (TypeError, ValueError):
            pairs = []
        if len(pairs) != 3 or any(len(pair) != 2 for pair in pairs):
            raise MotionConfigError(f'position_limits must be 3 (lower, upper) pairs [m], got '
                                    f'{software_limits!r}')
        lower, upper, sources = [], [], []
        for name, (stroke_low, stroke_high), (low, high) in zip(JOINT_NAMES, strokes, pairs):
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise MotionConfigError(f'position_limits[{name}] must be finite with lower < '
                                        f'upper, got ({low}, {high})')
            lower.append(max(low, stroke_low))
            upper.append(min(high, stroke_high))
            sources.append((SOFTWARE_LIMIT if low > stroke_low else STROKE,
                            SOFTWARE_LIMIT if high < stroke_high else STROKE))
            if not lower[-1] < upper[-1]:
                raise MotionConfigError(
                    f'position_limits[{name}] ({low}, {high}) m do not overlap the stroke '
                    f'({stroke_low}, {stroke_high}) m of geometry {geometry.name!r}')
        return cls(np.array(lower), np.array(upper), tuple(sources))

    def outside(self, joints: np.ndarray) -> np.ndarray:
        """Return the mask (N, 3) of slider positions outside the limits (NaN: not outside)."""
        with np.errstate(invalid='ignore'):
            return (joints < self.lower - POSITION_TOLERANCE) \
                | (joints > self.upper + POSITION_TOLERANCE)

    def describe(self, joints: np.ndarray) -> str:
        """Name every slider of ``joints`` (3,) outside, its value and the limit it passes."""
        parts = []
        for index, name in enumerate(JOINT_NAMES):
            value = joints[index]
            if value < self.lower[index] - POSITION_TOLERANCE:
                parts.append(f'{name} = {value:.6f} m is below its lower limit '
                             f'{self.lower[index]:.6f} m ({self.sources[index][0]})')
            elif value > self.upper[index] + POSITION_TOLERANCE:
                parts.append(f'{name} = {value:.6f} m is above its upper limit '
                             f'{self.upper[index]:.6f} m ({self.sources[index][1]})')
        return ', '.join(parts)
