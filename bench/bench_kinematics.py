"""Benchmark of ppm_driver.kinematics against a generic numerical solver (not a test).

Measures, through the public API and on one core (numpy's elementwise kernels are
single-threaded; the BLAS/OpenMP thread variables are reported as found, never changed):

* scalar latency of solve_inverse / solve_forward in the configured mode (pose or joints built
  beforehand, as a control loop holds them), and of solve_inverse_checked (IK + FK round trip,
  what the planner runs once per target);
* batch throughput for 1e6 poses (joint vectors): configured mode and all 8 modes;
* the same constraint equations solved by scipy.optimize.least_squares (4 unknowns, warm
  started 5 mm / 0.01 rad away from the answer, as a controller would), in the same run.

Run: ``python bench/bench_kinematics.py [--geometry sorting_cell] [--count 1000000]``.
Times are CPU time of this process (time.process_time), so that other processes sharing the
cores do not count; the wall-clock figure of the IK latency and the load average are printed
alongside.
"""

import argparse
import math
import os
import platform
import sys
import time
import timeit

import numpy as np
from scipy.optimize import least_squares

from ppm_driver import kinematics
from ppm_driver.kinematics import (load_geometry, Pose, solve_forward, solve_forward_batch,
                                   solve_forward_batch_all, solve_inverse, solve_inverse_batch,
                                   solve_inverse_batch_all, solve_inverse_checked)

TARGET_IK_LATENCY = 5e-6            # [s]
TARGET_IK_BATCH = 5e6               # [poses/s], configured mode
TARGET_IK_BATCH_ALL = 1e6           # [poses/s], all 8 modes
TARGET_RATIO = 100.0                # analytic / numerical
NUMERICAL_SAMPLES = 300
THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def inverse_residuals(unknowns, geometry, pose):
    """Constraints of the inverse problem; unknowns (y1, y2, y3, zc3) [m]."""
    y1, y2, y3, z_c3 = unknowns
    y, z, beta = pose
    z_f = z + geometry.l7 * math.sin(beta)
    return [(y - y1) ** 2 - geometry.l3 ** 2,
            (y + geometry.l3 - y2) ** 2 + (z - geometry.l1) ** 2 - geometry.l4 ** 2,
            (y - y3) ** 2 + (z_c3 - geometry.b3_height) ** 2 - geometry.l5 ** 2,
            (2 * geometry.a - geometry.l7 * math.cos(beta)) ** 2 + (z_f - z_c3) ** 2
            - geometry.l6 ** 2]


def forward_residuals(unknowns, geometry, joints):
    """Constraints of the direct problem; unknowns (y, z, beta, zc3) [m, m, rad, m]."""
    y, z, beta, z_c3 = unknowns
    return inverse_residuals((joints[0], joints[1], joints[2], z_c3), geometry, (y, z, beta))


def best_time(function, number: int, repeat: int = 7, timer=time.process_time) -> float:
    """Return the best mean CPU time [s] of ``number`` calls over ``repeat`` runs."""
    return min(timeit.repeat(function, number=number, repeat=repeat, timer=timer)) / number


def sample_poses(geometry, count: int, seed: int = 1) -> np.ndarray:
    """Poses around the named poses (most reachable in the configured modes)."""
    rng = np.random.default_rng(seed)
    centres = np.array([pose.as_array() for pose in geometry.named_poses.values()])
    picks = centres[rng.integers(0, len(centres), count)]
    noise = rng.normal(size=(count, 3)) * np.array([0.1, 0.02, 0.05])
    return picks + noise


def numerical_rate(geometry, poses: np.ndarray, inverse: bool):
    """Return (seconds per solve, fraction that converged onto the analytic answer)."""
    rng = np.random.default_rng(5)
    cases = []
    for row in poses:
        pose = Pose.from_array(row)
        try:
            joints = solve_inverse(geometry, pose)
        except kinematics.KinematicsError:
            continue
        z_c3 = pose.z + geometry.l7 * math.sin(pose.beta) + geometry.working_mode.w * math.sqrt(
            geometry.l6 ** 2 - (2 * geometry.a - geometry.l7 * math.cos(pose.beta)) ** 2)
        cases.append((pose, joints, z_c3))
        if len(cases) == NUMERICAL_SAMPLES:
            break
    jitter = rng.normal(size=(len(cases), 4)) * 0.005
    agreed = 0
    start = time.process_time()
    for (pose, joints, z_c3), shift in zip(cases, jitter):
        if inverse:
            guess = np.array([joints.y1, joints.y2, joints.y3, z_c3]) + shift
            result = least_squares(inverse_residuals, guess, args=(geometry, pose.as_array()))
            agreed += np.allclose(result.x[:3], joints.as_array(), atol=1e-6)
        else:
            guess = np.array([pose.y, pose.z, pose.beta, z_c3]) + shift
            result = least_squares(forward_residuals, guess,
                                   args=(geometry, joints.as_array()))
            agreed += np.allclose(result.x[:3], pose.as_array(), atol=1e-6)
    elapsed = time.process_time() - start
    return elapsed / len(cases), agreed / len(cases)


def main() -> int:
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--geometry', default='sorting_cell')
    parser.add_argument('--count', type=int, default=1_000_000, help='batch size')
    args = parser.parse_args()
    geometry = load_geometry(args.geometry)
    pose = geometry.named_poses['pick']
    joints = solve_inverse(geometry, pose)

    print(f'ppm_driver.kinematics benchmark, geometry {geometry.name}')
    print(f'python {platform.python_version()}, numpy {np.__version__}, '
          f'{os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}')
    print('thread variables (as found): ' + ', '.join(
        f'{name}={os.environ.get(name, "(unset)")}' for name in THREAD_VARIABLES))

    ik_latency = best_time(lambda: solve_inverse(geometry, pose), 100_000)
    ik_wall = best_time(lambda: solve_inverse(geometry, pose), 100_000,
                        timer=time.perf_counter)
    fk_latency = best_time(lambda: solve_forward(geometry, joints), 100_000)
    checked_latency = best_time(lambda: solve_inverse_checked(geometry, pose), 100_000)
    ik_numeric, ik_agree = numerical_rate(geometry, sample_poses(geometry, 2000), True)
    fk_numeric, fk_agree = numerical_rate(geometry, sample_poses(geometry, 2000), False)

    poses = sample_poses(geometry, args.count)
    batch_joints, valid = solve_inverse_batch(geometry, poses)
    joint_rows = np.where(valid[:, None], batch_joints, joints.as_array())
    rates = {}
    for label, function, data in (
            ('IK batch, configured mode', solve_inverse_batch, poses),
            ('IK batch, all 8 modes', solve_inverse_batch_all, poses),
            ('FK batch, configured mode', solve_forward_batch, joint_rows),
            ('FK batch, all 8 modes', solve_forward_batch_all, joint_rows)):
        rates[label] = len(data) / best_time(lambda: function(geometry, data), 1, repeat=5)

    def verdict(ok: bool) -> str:
        return 'meets target' if ok else 'BELOW target'

    print()
    print(f'{"measurement (CPU time)":40s} {"analytic":>14s} {"least_squares":>14s} '
          f'{"ratio":>9s}')
    print(f'{"scalar IK latency (configured)":40s} {ik_latency * 1e6:11.2f} us '
          f'{ik_numeric * 1e6:11.1f} us {ik_numeric / ik_latency:8.0f}x  '
          f'{verdict(ik_latency < TARGET_IK_LATENCY)} (< 5 us)')
    print(f'{"scalar FK latency (configured)":40s} {fk_latency * 1e6:11.2f} us '
          f'{fk_numeric * 1e6:11.1f} us {fk_numeric / fk_latency:8.0f}x')
    print(f'{"solve_inverse_checked (IK + FK check)":40s} {checked_latency * 1e6:11.2f} us '
          f'{ik_numeric * 1e6:11.1f} us {ik_numeric / checked_latency:8.0f}x')
    for label, rate in rates.items():
        numeric = 1.0 / (ik_numeric if label.startswith('IK') else fk_numeric)
        target = ''
        if label == 'IK batch, configured mode':
            target = f'  {verdict(rate > TARGET_IK_BATCH)} (> 5e6/s)'
        elif label == 'IK batch, all 8 modes':
            target = f'  {verdict(rate > TARGET_IK_BATCH_ALL)} (> 1e6/s)'
        print(f'{label + f" ({len(poses):.0e} rows)":40s} {rate:9.3g} /s  {numeric:9.3g} /s '
              f'{rate / numeric:8.0f}x{target}')
    ratio_ok = min(ik_numeric / ik_latency, fk_numeric / fk_latency) >= TARGET_RATIO
    print(f'{"scalar IK latency, wall clock":40s} {ik_wall * 1e6:11.2f} us')
    print()
    print(f'least_squares found the analytic answer in {100 * ik_agree:.0f}% (IK) and '
          f'{100 * fk_agree:.0f}% (FK) of {NUMERICAL_SAMPLES} warm-started solves; '
          f'every ratio >= 100x: {"yes" if ratio_ok else "NO"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
