"""Naive per-axis trapezoidal velocity profiles: the comparison baseline of the benchmark.

Each axis moves on its own (not time-synchronised) with a velocity limit and an acceleration
limit and no jerk limit: its acceleration jumps between 0 and +/-a_max, so the sampled jerk is
a_max / cycle_time at every jump. The streamer never uses these profiles.
"""

from typing import Sequence, Tuple

import numpy as np


def trapezoid_duration(distance: float, max_velocity: float, max_acceleration: float) -> float:
    """Return the time [s] of a rest-to-rest trapezoidal move over ``distance`` (any sign)."""
    distance = abs(distance)
    if distance == 0.0:
        return 0.0
    ramp = max_velocity / max_acceleration
    if distance <= max_velocity * ramp:  # triangle: the velocity limit is never reached
        return 2.0 * np.sqrt(distance / max_acceleration)
    return distance / max_velocity + ramp


def trapezoid_position(distance: float, max_velocity: float, max_acceleration: float,
                       t: np.ndarray) -> np.ndarray:
    """Return the travelled signed distance at times ``t`` [s] of one rest-to-rest move."""
    sign = 1.0 if distance >= 0.0 else -1.0
    length = abs(distance)
    total = trapezoid_duration(length, max_velocity, max_acceleration)
    t = np.clip(np.asarray(t, dtype=float), 0.0, total)
    if total == 0.0:
        return np.zeros_like(t)
    peak = min(max_velocity, np.sqrt(length * max_acceleration))
    ramp = peak / max_acceleration
    accelerating = 0.5 * max_acceleration * t ** 2
    cruising = 0.5 * peak * ramp + peak * (t - ramp)
    remaining = total - t
    braking = length - 0.5 * max_acceleration * remaining ** 2
    position = np.where(t < ramp, accelerating, np.where(t <= total - ramp, cruising, braking))
    return sign * position


def sample_trapezoids(start: Sequence[float], target: Sequence[float],
                      max_velocity: Sequence[float], max_acceleration: Sequence[float],
                      cycle_time: float) -> Tuple[np.ndarray, np.ndarray]:
    """Sample unsynchronised per-axis trapezoids once per cycle from ``start`` to ``target``.

    Returns ``(times, positions)``; times k * cycle_time for k = 0 .. ceil(T / cycle_time) where
    T is the longest axis duration.
    """
    start = np.asarray(start, dtype=float)
    distance = np.asarray(target, dtype=float) - start
    durations = [trapezoid_duration(d, v, a)
                 for d, v, a in zip(distance, max_velocity, max_acceleration)]
    count = int(np.ceil(max(durations) / cycle_time - 1e-9))
    times = np.arange(count + 1) * cycle_time
    columns = [start[i] + trapezoid_position(distance[i], max_velocity[i], max_acceleration[i],
                                             times) for i in range(len(start))]
    return times, np.stack(columns, axis=1)
