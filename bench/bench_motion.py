"""Benchmark of ppm_driver.motion: cycle compute, time optimality, trapezoids, sorting cell.

Run: ``.venv/bin/python bench/bench_motion.py [--rates 250 500 1000] [--moves 200]``.
Prints figures and ratios only (nothing is asserted): wall-clock timings depend on the machine.

1. Per-cycle compute of ``TrajectoryStreamer.step`` (Ruckig update + IK/FK + per-cycle guards +
   feedback + the simulated axes) p50/p99/max against the cycle budget, and the pre-motion
   planning time (sampling and checking the whole trajectory).
2. Executed duration (cycles streamed) against Ruckig's continuous time-optimal duration for
   the same limits (target ratio <= 1.01).
3. Against a naive per-axis trapezoidal velocity profile (not synchronised, no jerk limit):
   duration and peak sampled jerk.
4. The sorting cell as shipped (geometry 'sorting_cell', slider limits of config/motion.yaml,
   the stream rate and speed scaling of config/ppm_driver.yaml): pick -> destination -> pick
   for every destination of the geometry, the cycle time per parcel and parcels per hour,
   side by side with a time-optimal bound for the same limits (each slider alone, rest to
   rest, jerk-limited: no motion that keeps the per-slider limits is faster).
5. The worst goal the config allows: the longest plan (max_plan_duration) and the slowest
   scaling (min_speed_scaling): planning time and peak memory against a short plan.
"""

import argparse
import os
import pathlib
import sys
import time
import tracemalloc

import numpy as np
import ruckig
import yaml

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from ppm_driver.kinematics import (  # noqa: E402
    classify, identify_modes, Joints, KinematicsError, load_geometry, Pose, singularity_margins,
    solve_inverse)
from ppm_driver.config_paths import find_config  # noqa: E402
from ppm_driver.motion import (  # noqa: E402
    load_motion_config, Planner, run_until_idle, SimulatedAxes, SimulatedClock,
    TrajectoryStreamer, Waypoint)
from trapezoid import sample_trapezoids  # noqa: E402

SORTING_CYCLE = ['chute_left', 'pick', 'chute_right', 'pick']
PICK_ANCHORS = (1200, 2500)  # picks per hour of robotic parcel pickers
DWELLS = (0.0, 0.15, 0.3)  # s at each of the two stops of a parcel (grip at pick, drop)


def percentiles(values):
    """Return p50, p99 and max of ``values``."""
    values = np.asarray(values)
    return np.percentile(values, 50), np.percentile(values, 99), values.max()


def cycle_compute(geometry, config, space, repeats):
    """Return per-step wall and thread CPU times [s] and planning times [s] of the cycle.

    The CPU time of the thread leaves out time the scheduler gave to other processes; on a
    shared machine the wall-time tail shows mostly that.
    """
    steps, cpu, plans = [], [], []
    start = solve_inverse(geometry, geometry.named_poses['pick']).as_array()
    for _ in range(repeats):
        axes = SimulatedAxes(start, record=False)
        clock = SimulatedClock()
        streamer = TrajectoryStreamer(Planner(geometry, config), axes)
        began = time.perf_counter()
        streamer.start(SORTING_CYCLE, space)
        plans.append(time.perf_counter() - began)
        while streamer.active_goal_id is not None:
            began, began_cpu = time.perf_counter(), time.thread_time()
            streamer.step(clock.now())
            steps.append(time.perf_counter() - began)
            cpu.append(time.thread_time() - began_cpu)
            clock.advance(config.cycle_time)
    return steps, cpu, plans


def random_joint_moves(geometry, count, seed=3):
    """Return (start, target) joint pairs between random poses in the configured modes."""
    rng = np.random.default_rng(seed)
    joints = []
    while len(joints) < 2 * count:
        pose = Pose(rng.uniform(-0.3, 0.3), rng.uniform(0.35, 0.95), rng.uniform(-0.45, 0.8))
        try:
            value = solve_inverse(geometry, pose)
            ok = identify_modes(geometry, value, pose) == geometry.modes and classify(
                singularity_margins(geometry, value, pose), geometry.thresholds).level == 'ok'
        except KinematicsError:
            ok = False
        if ok:
            joints.append(value.as_array())
    return list(zip(joints[0::2], joints[1::2]))


def optimal_duration(start, target, limits):
    """Return Ruckig's continuous time-optimal duration [s] of a rest-to-rest move."""
    otg = ruckig.Ruckig(3)
    inp = ruckig.InputParameter(3)
    inp.current_position, inp.target_position = list(start), list(target)
    inp.max_velocity = list(limits.max_velocity)
    inp.max_acceleration = list(limits.max_acceleration)
    inp.max_jerk = list(limits.max_jerk)
    trajectory = ruckig.Trajectory(3)
    otg.calculate(inp, trajectory)
    return trajectory.duration


def executed_duration(planner, start, target, space='joint'):
    """Stream a move on simulated axes; return (executed time [s], peak jerk [m/s^3])."""
    axes = SimulatedAxes(start)
    streamer = TrajectoryStreamer(planner, axes)
    streamer.start([Joints(*target)], space)
    result = run_until_idle(streamer, SimulatedClock())
    history = np.array(axes.history)
    dt = planner.config.cycle_time
    jerk = np.diff(history, n=3, axis=0) / dt ** 3
    # The goal check reads the position one cycle after the last setpoint.
    return result.time_from_start - dt, np.abs(jerk).max(), result.succeeded


def shipped_parameters():
    """Return (stream rate [Hz], default speed scaling) of config/ppm_driver.yaml."""
    data = yaml.safe_load(find_config('ppm_driver.yaml').read_text())['/**']['ros__parameters']
    return float(data['rates']['stream_hz']), float(data.get('speed_scaling', 1.0))


def slider_bound(start, target, limits):
    """Return the time-optimal rest-to-rest duration [s] of the slowest slider alone."""
    otg = ruckig.Ruckig(1)
    trajectory = ruckig.Trajectory(1)
    longest = 0.0
    for index, (first, last) in enumerate(zip(start, target)):
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.target_position = [float(first)], [float(last)]
        inp.max_velocity = [limits.max_velocity[index]]
        inp.max_acceleration = [limits.max_acceleration[index]]
        inp.max_jerk = [limits.max_jerk[index]]
        otg.calculate(inp, trajectory)
        longest = max(longest, trajectory.duration)
    return longest


def shipped_cell(geometry, base):
    """Section 4: pick -> destination -> pick over the destination list, shipped settings."""
    rate, scaling = shipped_parameters()
    config = base.with_control_rate(rate)
    planner = Planner(geometry, config)
    limits = config.joint_limits.time_scaled(scaling)
    pick = solve_inverse(geometry, geometry.named_poses['pick']).as_array()
    print(f'\n4. Sorting cell as shipped: {len(geometry.destinations)} destinations, '
          f'{rate:g} Hz, speed scaling {scaling:g}, pick -> destination -> pick')
    totals = {'joint': [], 'cartesian': []}
    bounds = []
    for name in geometry.destinations:
        target = solve_inverse(geometry, geometry.named_poses[name]).as_array()
        bound = slider_bound(pick, target, limits) + slider_bound(target, pick, limits)
        bounds.append(bound)
        row = []
        for space in totals:
            plan = planner.plan(pick, [name, 'pick'], space)
            totals[space].append(plan.duration if plan.ok else np.nan)
            row.append(f'{space} {plan.duration:.3f} s{"" if plan.ok else " (REJECTED)"}')
        print(f'  {name:14s} {", ".join(row)}; bound {bound:.3f} s; joint / bound '
              f'{totals["joint"][-1] / bound:.3f}')
    bound = float(np.mean(bounds))
    print(f'  mean per parcel: joint {np.mean(totals["joint"]):.3f} s, cartesian '
          f'{np.mean(totals["cartesian"]):.3f} s, time-optimal bound {bound:.3f} s '
          f'(joint / bound {np.mean(totals["joint"]) / bound:.3f})')
    for dwell in DWELLS:
        per = {space: 3600.0 / (np.mean(values) + 2 * dwell) for space, values in totals.items()}
        print(f'  parcels/h with {dwell:.2f} s dwell at pick and at the chute: joint '
              f'{per["joint"]:5.0f}, cartesian {per["cartesian"]:5.0f}, bound '
              f'{3600.0 / (bound + 2 * dwell):5.0f}')
    print(f'  limits: sliders v={limits.max_velocity[0]:g} m/s a={limits.max_acceleration[0]:g} '
          f'm/s^2 j={limits.max_jerk[0]:g} m/s^3 (config/motion.yaml x speed scaling); robotic '
          f'parcel pickers reach about {PICK_ANCHORS[0]}-{PICK_ANCHORS[1]} picks/h')


def _timed_plan(planner, start, points, space='joint', scaling=None):
    """Return (plan, wall seconds, peak traced memory [bytes]) of one planning."""
    tracemalloc.start()
    began = time.perf_counter()
    plan = planner.plan(start, points, space, scaling)
    elapsed = time.perf_counter() - began
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return plan, elapsed, peak


def worst_goal(geometry, base):
    """Section 5: planning time and memory of the worst goal the config allows."""
    rate, _ = shipped_parameters()
    config = base.with_control_rate(rate)
    planner = Planner(geometry, config)
    pick = solve_inverse(geometry, geometry.named_poses['pick']).as_array()
    longest = config.max_plan_duration
    print(f'\n5. Worst allowed goal at {rate:g} Hz: max_plan_duration {longest:g} s, '
          f'min_speed_scaling {config.min_speed_scaling:g}')
    cases = [('short: pick -> chute_right_3', ['chute_right_3'], 'joint', None),
             (f'longest: time_from_start {0.1 * longest:g} s', [
                 Waypoint('chute_right_3', time_from_start=0.1 * longest)], 'joint', None),
             (f'longest: time_from_start {longest:g} s', [
                 Waypoint('chute_right_3', time_from_start=longest - 1.0)], 'joint', None),
             ('the same in cartesian space', [
                 Waypoint('chute_right_3', time_from_start=longest - 1.0)], 'cartesian', None),
             (f'slowest: speed scaling {config.min_speed_scaling:g}', ['chute_right_3'],
              'cartesian', config.min_speed_scaling)]
    reference = None
    for label, points, space, scaling in cases:
        plan, elapsed, peak = _timed_plan(planner, pick, points, space, scaling)
        reference = reference or (elapsed, peak)
        print(f'  {label:42s} plan {plan.duration:6.2f} s ({plan.duration * rate:6.0f} cycles'
              f'), planning {elapsed * 1e3:7.1f} ms = {elapsed * rate:5.0f} cycles, peak '
              f'memory {peak / 1e6:5.2f} MB ({peak / reference[1]:4.1f}x the short one)')
    print('  (planning runs outside the streamer\'s lock: setpoints and stop() go on meanwhile)')


def main(argv=None):
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[250.0, 500.0, 1000.0])
    parser.add_argument('--moves', type=int, default=100, help='random moves for section 2-3')
    parser.add_argument('--repeats', type=int, default=5, help='sorting cycles per rate')
    args = parser.parse_args(argv)
    geometry = load_geometry('sorting_cell')
    base = load_motion_config('motion')
    limits = base.joint_limits
    load = ', '.join(f'{v:.1f}' for v in os.getloadavg())
    print(f'ppm_driver.motion benchmark ({os.cpu_count()} CPUs, load average {load}), '
          'geometry sorting_cell, config/motion.yaml limits:')
    print(f'  sliders v={limits.max_velocity[0]} m/s a={limits.max_acceleration[0]} m/s^2 '
          f'j={limits.max_jerk[0]} m/s^3 (per slider); task v={base.task_limits.max_velocity}'
          f' a={base.task_limits.max_acceleration} j={base.task_limits.max_jerk}')

    print('\n1. Per-cycle compute of TrajectoryStreamer.step (sorting cycle, simulated axes)')
    for rate in args.rates:
        config = base.with_control_rate(rate)
        budget = config.cycle_time
        for space in ('joint', 'cartesian'):
            steps, cpu, plans = cycle_compute(geometry, config, space, args.repeats)
            p50, p99, worst = percentiles(steps)
            c50, c99, _ = percentiles(cpu)
            print(f'  {rate:6.0f} Hz {space:9s} (budget {budget * 1e3:.2f} ms): wall p50 '
                  f'{p50 * 1e6:5.0f} us p99 {p99 * 1e6:6.0f} us max {worst * 1e6:6.0f} us, '
                  f'p99/budget {p99 / budget:6.3f}; CPU p50 {c50 * 1e6:5.0f} us p99 '
                  f'{c99 * 1e6:5.0f} us, p99/budget {c99 / budget:5.3f}')
            print(f'  {"":18s}planning + checking the 4 segments before motion: p50 '
                  f'{np.median(plans) * 1e3:5.1f} ms = {np.median(plans) / budget:4.1f} '
                  f'cycles, max {np.max(plans) / budget:4.1f} cycles (lookahead_cycles for '
                  'preemption should exceed it)')

    print('\n2./3. Random rest-to-rest joint moves: executed vs time-optimal vs trapezoids')
    moves = random_joint_moves(geometry, args.moves)
    for rate in args.rates:
        config = base.with_control_rate(rate)
        planner = Planner(geometry, config)
        plain, slowed, trap_ratios, jerk_ratios, failed = [], [], [], [], 0
        for start, target in moves:
            slowdown = planner.plan(start, [Joints(*target)]).segments[0].slowdown
            executed, jerk, ok = executed_duration(planner, start, target)
            if not ok:
                failed += 1
                continue
            optimal = optimal_duration(start, target, limits)
            (plain if slowdown >= 1.0 else slowed).append((executed / optimal, slowdown))
            times, positions = sample_trapezoids(start, target, limits.max_velocity,
                                                 limits.max_acceleration, config.cycle_time)
            trap_jerk = np.abs(np.diff(positions, n=3, axis=0)).max() / config.cycle_time ** 3
            trap_ratios.append(times[-1] / executed)
            jerk_ratios.append(trap_jerk / jerk)
        ratios = np.array([r for r, _ in plain])
        print(f'  {rate:6.0f} Hz: {len(ratios)} moves at full speed: executed / Ruckig optimal '
              f'mean {ratios.mean():.4f}, max {ratios.max():.4f}, '
              f'{np.mean(ratios <= 1.01) * 100:.0f}% <= 1.01 (whole cycles: <= 1 + dt/T)')
        if slowed:
            print(f'           {len(slowed)} moves slowed down in a warning band (platform '
                  f'speed): executed / optimal mean {np.mean([r for r, _ in slowed]):.3f}, '
                  f'slowdown mean {np.mean([f for _, f in slowed]):.3f}; {failed} not executed')
        print(f'           trapezoid duration / executed: mean {np.mean(trap_ratios):.3f} '
              f'(min {np.min(trap_ratios):.3f}, max {np.max(trap_ratios):.3f}); trapezoid peak '
              f'jerk / executed peak jerk: mean {np.mean(jerk_ratios):.0f}x '
              f'(a_max / dt against j_max)')

    shipped_cell(geometry, base)
    worst_goal(geometry, base)
    return 0


if __name__ == '__main__':
    sys.exit(main())
