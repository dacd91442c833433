"""The benchmark's naive baseline: per-axis trapezoids reach their targets at their own times."""

import importlib.util
import pathlib

import numpy as np
import pytest

_SOURCE = pathlib.Path(__file__).resolve().parents[2] / 'bench' / 'trapezoid.py'
_SPEC = importlib.util.spec_from_file_location('bench_trapezoid', _SOURCE)
trapezoid = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(trapezoid)
sample_trapezoids = trapezoid.sample_trapezoids
trapezoid_duration = trapezoid.trapezoid_duration


def test_trapezoid_and_triangle_durations():
    """Trapezoid and triangle durations match the closed forms."""
    # Reaches 1 m/s after 0.5 s and 0.25 m: 1 m takes 0.5 + 0.75 / 1 + 0.5 = 1.5 s.
    assert trapezoid_duration(1.0, 1.0, 2.0) == pytest.approx(1.5)
    # 0.2 m never reaches 1 m/s: 2 * sqrt(0.2 / 2).
    assert trapezoid_duration(-0.2, 1.0, 2.0) == pytest.approx(2 * np.sqrt(0.1))
    assert trapezoid_duration(0.0, 1.0, 2.0) == 0.0


def test_sampled_trapezoids_respect_velocity_and_end_unsynchronised():
    """Sampled trapezoids keep the velocity limit and end at different times."""
    dt = 0.001
    times, positions = sample_trapezoids([0, 0, 0], [1.0, -0.2, 0.0], [1.0, 1.0, 1.0],
                                         [2.0, 2.0, 2.0], dt)
    assert np.allclose(positions[-1], [1.0, -0.2, 0.0])
    velocity = np.diff(positions, axis=0) / dt
    assert np.max(np.abs(velocity)) <= 1.0 + 1e-9
    # Axis 2 is done long before axis 1: not synchronised.
    done2 = times[np.argmax(np.isclose(positions[:, 1], -0.2))]
    assert done2 < 0.7 * times[-1]
