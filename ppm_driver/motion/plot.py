"""Plot a plan: slider position, velocity, acceleration, jerk and the singularity margins.

Imported lazily by ``ppm-plan --plot`` (matplotlib with the Agg backend, no display needed).
Velocity, acceleration and jerk are the differences of consecutive setpoints over the cycle
time, which is what the drives receive.
"""

import numpy as np

from ppm_driver.kinematics import Geometry
from ppm_driver.motion.config import MotionConfig
from ppm_driver.motion.guards import joint_differences, threshold_values
from ppm_driver.motion.plan import Plan

ANGLE_MARGINS = ('parallel_theta',)


def plot_plan(plan: Plan, geometry: Geometry, config: MotionConfig, path: str) -> None:
    """Write a PNG of ``plan`` to ``path`` with the limits and thresholds as lines."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    times, joints, _, margins = plan.samples()
    start = joints[:1]
    rates = joint_differences(np.repeat(start, 3, axis=0), joints, config.cycle_time)
    limits = config.joint_limits
    rows = [('position [m]', joints, [lo for lo, _ in geometry.joint_limits]
             + [hi for _, hi in geometry.joint_limits]),
            ('velocity [m/s]', rates[0], limits.max_velocity),
            ('acceleration [m/s²]', rates[1], limits.max_acceleration),
            ('jerk [m/s³]', rates[2], limits.max_jerk)]
    figure, axes = pyplot.subplots(6, 1, figsize=(9, 15), sharex=True)
    for axis, (label, values, bounds) in zip(axes, rows):
        for index in range(3):
            axis.plot(times, values[:, index], label=f'y{index + 1}')
        for bound in sorted(set(float(b) for b in bounds)):
            if label.startswith('position'):
                axis.axhline(bound, color='k', linestyle='--', linewidth=0.8)
            else:
                axis.axhline(bound, color='k', linestyle='--', linewidth=0.8)
                axis.axhline(-bound, color='k', linestyle='--', linewidth=0.8)
        axis.set_ylabel(label)
        axis.legend(loc='upper right', fontsize='small')
    reject = threshold_values(geometry.thresholds.reject)
    warn = threshold_values(geometry.thresholds.warn)
    for axis, names, unit in ((axes[4], [n for n in margins if n not in ANGLE_MARGINS], 'm'),
                              (axes[5], list(ANGLE_MARGINS), 'rad')):
        for name in names:
            line, = axis.plot(times, margins[name], label=name)
            axis.axhline(reject[name], color=line.get_color(), linestyle='--', linewidth=0.8)
            axis.axhline(warn[name], color=line.get_color(), linestyle=':', linewidth=0.8)
        axis.set_ylabel(f'margin [{unit}]')
        axis.legend(loc='upper right', fontsize='small', ncol=2)
    axes[4].set_yscale('log')
    if plan.report.first_violation_time is not None:
        for axis in axes:
            axis.axvline(plan.report.first_violation_time, color='r', linewidth=1.0)
    status = 'OK' if plan.ok else f'REJECTED: {plan.report.reason}'
    axes[0].set_title(f'{geometry.name}: {status}', fontsize='small', wrap=True)
    axes[-1].set_xlabel('time [s] (dashed: reject / limits, dotted: warn)')
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    pyplot.close(figure)
