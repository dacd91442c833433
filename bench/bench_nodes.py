"""Benchmark of the ROS 2 nodes: service round trip and state publishing rate (not a test).

* ``solve_ik`` round trip (kinematics node, its own process) against a trivial std_srvs/Trigger
  service (its own process), calls interleaved in the same run from one client with ONE
  persistent executor; p50 and p99 of both and their ratio (target: solve_ik p50 < 1.5x).
* achieved ``joint_states`` rate of ``bringup --sim`` against the configured ``rates.state_hz``.

Run: ``.venv/bin/python bench/bench_nodes.py [--calls N] [--seconds S] [--json]``. DDS stays on
loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in a ROS domain of this run's own.
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from typing import Dict, List

# A domain of this run's own, inherited by the servers it starts (PPM_BENCH_DOMAIN_ID).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('PPM_BENCH_DOMAIN_ID', str(150 + os.getpid() % 80))
os.environ['ROS_DOMAIN_ID'] = os.environ['PPM_BENCH_DOMAIN_ID']

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from ppm_interfaces.srv import SolveIK  # noqa: E402

NAMESPACE = '/bench'
TABLE2_POSE = SolveIK.Request(y=-0.08459, z=0.42872, beta=0.3045)
TARGET_RATIO = 1.5
STATE_RATES = (50.0, 200.0)
STARTUP_TIMEOUT = 40.0
CALL_TIMEOUT = 5.0


def trivial_server() -> None:
    """Serve /bench/trivial (std_srvs/Trigger answering success) until Ctrl-C."""
    rclpy.init()
    node = rclpy.create_node('trivial', namespace=NAMESPACE)

    def answer(request, response):
        response.success = True
        return response

    node.create_service(Trigger, 'trivial', answer)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def start(args: List[str]) -> subprocess.Popen:
    """Start a Python module of this interpreter with the benchmark's environment."""
    return subprocess.Popen([sys.executable, *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=dict(os.environ),
                            start_new_session=True)


def stop(process: subprocess.Popen) -> None:
    """SIGINT, then kill after 10 s."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(10.0)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def call(executor, node, client, request) -> float:
    """Return the round trip [s] of one call, spinning a persistent executor until done."""
    begin = time.perf_counter()
    future = client.call_async(request)
    while not future.done():
        executor.spin_once(timeout_sec=0.01)
        if time.perf_counter() - begin > CALL_TIMEOUT:
            raise TimeoutError(f'{client.srv_name}: no answer within {CALL_TIMEOUT} s')
    return time.perf_counter() - begin


def percentiles(samples: List[float]) -> Dict[str, float]:
    """Return p50 and p99 in milliseconds."""
    values = np.asarray(samples) * 1e3
    return {'p50_ms': float(np.percentile(values, 50)), 'p99_ms': float(np.percentile(values, 99))}


def bench_round_trip(calls: int) -> Dict[str, object]:
    """solve_ik against Trigger, interleaved."""
    servers = [start(['-m', 'ppm_driver.nodes.kinematics_node', '--ros-args', '-r',
                      f'__ns:={NAMESPACE}', '-p', 'geometry:=paper_example']),
               start([__file__, '--trivial-server'])]
    node = rclpy.create_node('bench_client', namespace=NAMESPACE)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        ik = node.create_client(SolveIK, 'solve_ik')
        trivial = node.create_client(Trigger, 'trivial')
        for client in (ik, trivial):
            if not client.wait_for_service(timeout_sec=STARTUP_TIMEOUT):
                raise RuntimeError(f'{client.srv_name} not offered')
        for _ in range(20):                               # warm up both paths
            call(executor, node, ik, TABLE2_POSE)
            call(executor, node, trivial, Trigger.Request())
        ik_times, trivial_times = [], []
        for _ in range(calls):
            ik_times.append(call(executor, node, ik, TABLE2_POSE))
            trivial_times.append(call(executor, node, trivial, Trigger.Request()))
    finally:
        executor.shutdown()
        node.destroy_node()
        for server in servers:
            stop(server)
    ik_stats, trivial_stats = percentiles(ik_times), percentiles(trivial_times)
    return {'calls': calls, 'solve_ik': ik_stats, 'trigger': trivial_stats,
            'ratio_p50': ik_stats['p50_ms'] / trivial_stats['p50_ms'],
            'ratio_p99': ik_stats['p99_ms'] / trivial_stats['p99_ms']}


def bench_state_rate(rate: float, seconds: float) -> Dict[str, float]:
    """Achieved joint_states rate of bringup --sim at a configured rate."""
    namespace = f'{NAMESPACE}_state'
    process = start(['-m', 'ppm_driver.nodes.bringup', '--sim', '--no-demo-cycle',
                     '--namespace', namespace.strip('/'), '--ros-args', '-p',
                     f'rates.state_hz:={rate}'])
    node = rclpy.create_node('bench_state', namespace=namespace)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stamps: List[float] = []
    node.create_subscription(JointState, 'joint_states',
                             lambda _: stamps.append(time.monotonic()), 100)
    try:
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while len(stamps) < 10 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        if len(stamps) < 10:
            raise RuntimeError('no joint_states from bringup --sim')
        stamps.clear()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        stop(process)
    achieved = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    return {'configured_hz': rate, 'achieved_hz': achieved, 'ratio': achieved / rate}


def main(argv: List[str] = None) -> int:
    """Run both benchmarks and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--calls', type=int, default=500, help='calls per service')
    parser.add_argument('--seconds', type=float, default=5.0, help='joint_states window [s]')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--trivial-server', action='store_true', help=argparse.SUPPRESS)
    options = parser.parse_args(argv)
    if options.trivial_server:
        trivial_server()
        return 0
    rclpy.init()
    try:
        report = {'round_trip': bench_round_trip(options.calls),
                  'joint_states': [bench_state_rate(rate, options.seconds)
                                   for rate in STATE_RATES]}
    finally:
        rclpy.try_shutdown()
    if options.json:
        print(json.dumps(report))
        return 0
    trip = report['round_trip']
    print(f'service round trip over {trip["calls"]} interleaved calls (loopback DDS):')
    for name in ('solve_ik', 'trigger'):
        print(f'  {name:9s} p50 {trip[name]["p50_ms"]:.3f} ms   p99 {trip[name]["p99_ms"]:.3f} ms')
    verdict = 'meets' if trip['ratio_p50'] < TARGET_RATIO else 'MISSES'
    print(f'  solve_ik / Trigger: p50 {trip["ratio_p50"]:.2f}x, p99 {trip["ratio_p99"]:.2f}x '
          f'({verdict} the target < {TARGET_RATIO}x at p50)')
    print('joint_states of bringup --sim:')
    for entry in report['joint_states']:
        print(f'  configured {entry["configured_hz"]:6.1f} Hz, achieved '
              f'{entry["achieved_hz"]:6.1f} Hz ({entry["ratio"]:.3f})')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
