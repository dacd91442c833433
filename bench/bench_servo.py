"""Servo benchmark: SYNC rate and jitter with the driver's process loaded or not, bus load.

The setting of ``bringup --sim``: three fake drives in a process of their own
(:class:`~ppm_driver.fake_drives.FakeDriveProcess`) and the DriveSystem in this process,
joined by the ``ppm_ipc`` bus between processes; a recorder process takes every frame with
the time its sender stamped on it. The drives are enabled and a thread
streams setpoints every cycle.

* SYNC: achieved rate, missed cycles (an interval over 1.5 periods as the recorder saw it; a
  recorder stalled beyond its socket buffers loses frames, so the cycle's own overrun count is
  printed beside it) and the jitter of the
  SYNC intervals (p50, p99, max), at 500 Hz and 1 kHz, with the cycle at the normal scheduler
  and at SCHED_FIFO, each with this process idle and loaded like the node side of bringup
  (an rclpy executor serving a 1 kHz JointState publisher and its subscriber, plus two
  pure-Python threads standing for planning and IK); and, for comparison, the same cycle as a
  thread in this process (``cycle_process: false``), loaded and not.  Targets: p99 jitter
  < 0.5 ms at 500 Hz with SCHED_FIFO, < 1 ms without; 1 kHz at >= 0.99 of the rate with no
  missed cycle over ``--sustain`` seconds.
* Bus load at 500 Hz and 1 kHz from the frames actually sent (each frame's wire length with
  its real stuff bits) against 1 Mbit/s, with and without the velocity TPDO.
* Heartbeat loss: time from a drive going silent to the fault, against 3 heartbeat periods.

Usage: ``.venv/bin/python bench/bench_servo.py [--seconds 10] [--sustain 60]``.  Prints
figures and ratios; asserts nothing (timing on a shared machine is not a test).
"""

import argparse
import dataclasses
import json
import math
import os
import pathlib
import statistics
import subprocess
import sys
import threading
import time
from typing import Callable, Dict, List, Optional

REPO = pathlib.Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '61')

from ppm_driver.fake_drives import FakeDriveProcess, FaultKind  # noqa: E402
from ppm_driver.rt import set_switch_interval  # noqa: E402
from ppm_driver.servo import (DriveSystem, ServoConfig, ServoError,  # noqa: E402
                              load_servo_config)

NODE_IDS = (1, 2, 3)
BUS_CAPACITY_BPS = 1_000_000
FIFO_PRIORITY = 50
#: p99 jitter targets [s]: with SCHED_FIFO, and without.
TARGET_P99_FIFO_S = 0.0005
TARGET_P99_NORMAL_S = 0.001
#: Amplitude [m] and frequency [Hz] of the streamed setpoints.
AMPLITUDE_M = 0.01
FREQUENCY_HZ = 0.5
#: Rate of the JointState publisher of the load [Hz] and its pure-Python threads.
LOAD_PUBLISH_HZ = 1000.0
LOAD_CPU_THREADS = 2
_RUNS = iter(range(1_000_000))


#: The recorder: a process of its own (its receive work must not load the driver's).
RECORDER = '''
import json, sys, time, can
from ppm_driver.canbus.frames import frame_bits
bus = can.Bus(interface="ppm_ipc", channel=sys.argv[1])
print("ready", flush=True)
seconds = float(sys.stdin.readline())
syncs, frames, bits, plain = [], 0, 0, 0
end = time.monotonic() + seconds
while time.monotonic() < end:
    msg = bus.recv(0.1)
    if msg is None or msg.is_error_frame:
        continue
    frames += 1
    bits += frame_bits(msg)
    plain += frame_bits(msg, stuffing=False)
    if msg.arbitration_id == 0x080:
        syncs.append(msg.timestamp)
bus.shutdown()
print(json.dumps({"syncs": syncs, "frames": frames, "bits": bits, "plain": plain}))
'''


class Recorder:
    """A ``ppm_ipc`` endpoint in a child process: SYNC send times and bits of every frame."""

    def __init__(self, channel: str) -> None:
        self._child = subprocess.Popen([sys.executable, '-c', RECORDER, channel],
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                       text=True, cwd=REPO)
        if self._child.stdout.readline().strip() != 'ready':
            raise RuntimeError('the recorder process did not start')

    def record(self, seconds: float) -> Dict[str, object]:
        """Record for ``seconds``; return the SYNC times [s] and frame and bit counts."""
        self._child.stdin.write(f'{seconds}\n')
        self._child.stdin.flush()
        return json.loads(self._child.stdout.readline())

    def close(self) -> None:
        """Stop the child."""
        if self._child.poll() is None:
            self._child.kill()
        self._child.wait()
        self._child.stdin.close()
        self._child.stdout.close()


class RclpyLoad:
    """The node side's load in this process: an executor, a 1 kHz topic, busy threads."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import MultiThreadedExecutor
        from sensor_msgs.msg import JointState

        self._rclpy = rclpy
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node(f'ppm_bench_load_{os.getpid()}', context=self._context)
        publisher = self._node.create_publisher(JointState, 'bench_joint_states', 10)
        self.received = 0

        def publish() -> None:
            message = JointState(name=['slider_1', 'slider_2', 'slider_3'])
            message.header.stamp = self._node.get_clock().now().to_msg()
            message.position = [0.1, 0.2, 0.3]
            publisher.publish(message)

        def receive(_message: JointState) -> None:
            self.received += 1

        self._node.create_timer(1.0 / LOAD_PUBLISH_HZ, publish)
        self._node.create_subscription(JointState, 'bench_joint_states', receive, 10)
        self._executor = MultiThreadedExecutor(num_threads=3, context=self._context)
        self._executor.add_node(self._node)
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._executor.spin, daemon=True)]
        self._threads += [threading.Thread(target=self._busy, daemon=True)
                          for _ in range(LOAD_CPU_THREADS)]
        for thread in self._threads:
            thread.start()

    def _busy(self) -> None:
        while not self._stop.is_set():
            sum(i * i for i in range(2000))          # pure Python: holds the GIL

    def close(self) -> None:
        """Stop the threads and the executor."""
        self._stop.set()
        self._executor.shutdown(2.0)
        for thread in self._threads:
            thread.join(2.0)
        self._node.destroy_node()
        self._rclpy.shutdown(context=self._context)


def percentile(values: List[float], share: float) -> float:
    """Return the ``share`` quantile (0..1) of ``values`` (nearest rank)."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(share * len(ordered)) - 1))]


def sim_config(cycle_time: float, priority: int, process: bool = True,
               velocity_pdo: bool = True) -> ServoConfig:
    """Return servo_sim on a fresh ppm_ipc channel with the given cycle settings.

    With ``priority`` 0 every thread of the master runs at the normal scheduler; otherwise the
    master's receive and supervisor threads run 10 below the cycle, as shipped (50 / 40).
    """
    channel = f'ppm-bench-{os.getpid()}-{next(_RUNS)}'
    return dataclasses.replace(load_servo_config('servo_sim').with_bus('ppm_ipc', channel),
                               cycle_time=cycle_time, cycle_thread_priority=priority,
                               master_thread_priority=max(0, priority - 10),
                               cycle_process=process, velocity_pdo=velocity_pdo)


def run_cycle(config: ServoConfig, seconds: float, loaded: bool,
              fakes_priority: int) -> Dict[str, float]:
    """Enable three fakes, stream setpoints, record ``seconds``; return rate/jitter/load."""
    fakes = FakeDriveProcess('ppm_ipc', config.channel, NODE_IDS, priority=fakes_priority)
    recorder = Recorder(config.channel)
    system = DriveSystem(config)
    load: Optional[RclpyLoad] = None
    stop = threading.Event()
    try:
        system.open()
        system.configure()
        system.enable()
        start = system.actual_positions()

        def stream() -> None:
            begin = time.monotonic()
            try:
                while not stop.is_set():
                    system.wait_for_cycle(1.0)
                    offset = AMPLITUDE_M * math.sin(2 * math.pi * FREQUENCY_HZ
                                                    * (time.monotonic() - begin))
                    system.send_setpoints([p + offset for p in start])
            except ServoError:
                pass      # a fault stops the streaming; it is reported with the figures

        streamer = threading.Thread(target=stream, daemon=True)
        streamer.start()
        load = RclpyLoad() if loaded else None
        time.sleep(1.0)                        # settle
        overruns_before = system.status().cycle_overruns
        sent_before, began = system.wait_for_cycle(1.0, 0), time.monotonic()
        recording = recorder.record(seconds)
        sent, elapsed = system.wait_for_cycle(1.0, 0) - sent_before, time.monotonic() - began
        overruns = system.status().cycle_overruns - overruns_before
        stop.set()
        streamer.join(2.0)
        status = system.status()
        faults = [str(f) for f in system.faults()]
    finally:
        if load is not None:
            load.close()
        system.close()
        recorder.close()
        fakes.close()
    result = figures(recording, config.cycle_time, faults, status.cycle_realtime)
    result['overruns'] = overruns
    result['own_rate_hz'] = sent / elapsed     # SYNCs the cycle counted, whatever was recorded
    return result


def figures(recording: Dict[str, object], period: float, faults: List[str],
            realtime: bool) -> Dict[str, float]:
    """Return rate, missed cycles, jitter and bits per cycle of a recording."""
    syncs = recording['syncs']
    intervals = [b - a for a, b in zip(syncs, syncs[1:])]
    jitter = [abs(i - period) for i in intervals]
    span = syncs[-1] - syncs[0] if len(syncs) > 1 else float('nan')
    cycles = max(len(syncs), 1)
    nan = float('nan')
    return {
        'rate_hz': (len(syncs) - 1) / span if span > 0 else nan,
        'missed': sum(1 for i in intervals if i > 1.5 * period),
        'jitter_p50_s': percentile(jitter, 0.50) if jitter else nan,
        'jitter_p99_s': percentile(jitter, 0.99) if jitter else nan,
        'jitter_max_s': max(jitter) if jitter else nan,
        'interval_mean_s': statistics.fmean(intervals) if intervals else nan,
        'frames_per_cycle': recording['frames'] / cycles,
        'bits_per_cycle': recording['bits'] / cycles,
        'bits_per_cycle_unstuffed': recording['plain'] / cycles,
        'faults': len(faults),
        'first_fault': faults[0] if faults else '',
        'realtime': realtime,
    }


def heartbeat_detection(seconds_budget: float = 5.0) -> Optional[float]:
    """Return the time [s] from a drive going silent to the heartbeat fault."""
    config = sim_config(0.002, 0)
    fakes = FakeDriveProcess('ppm_ipc', config.channel, NODE_IDS)
    detected: List[float] = []
    try:
        with DriveSystem(config) as system:
            system.configure()
            system.enable()
            system.add_fault_listener(lambda error: detected.append(time.monotonic()))
            silent_at = time.monotonic()
            fakes.inject(2, FaultKind.HEARTBEAT_STOP)
            deadline = silent_at + seconds_budget
            while not detected and time.monotonic() < deadline:
                time.sleep(0.001)
            heartbeat_faults = [f for f in system.faults() if 'heartbeat' in str(f)]
            return (detected[0] - silent_at) if detected and heartbeat_faults else None
    finally:
        fakes.close()


def fakes_priority(cycle_priority: int) -> int:
    """Return the fakes' SCHED_FIFO priority: below the cycle's, as bringup --sim does."""
    return max(cycle_priority - 10, 0)


def can_use_fifo() -> bool:
    """Return whether this process may use SCHED_FIFO."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True
    except (AttributeError, OSError):
        return False


def report_cycle(label: str, result: Dict[str, float], nominal_hz: float,
                 target_p99_s: float) -> None:
    """Print one cycle measurement with its ratios to the targets."""
    print(f'{label}{"" if result["realtime"] else " [cycle not at SCHED_FIFO]"}:')
    print(f'  rate {result["rate_hz"]:7.1f} Hz (ratio to {nominal_hz:g} Hz: '
          f'{result["rate_hz"] / nominal_hz:.4f}), missed {result["missed"]} (cycle\'s own '
          f'overruns {result["overruns"]}); jitter '
          f'p50 {result["jitter_p50_s"] * 1e3:.3f} ms, p99 {result["jitter_p99_s"] * 1e3:.3f} '
          f'ms (ratio to {target_p99_s * 1e3:g} ms: {result["jitter_p99_s"] / target_p99_s:.2f})'
          f', max {result["jitter_max_s"] * 1e3:.3f} ms')
    print(f'  SYNCs the cycle sent: {result["own_rate_hz"]:7.1f} Hz (ratio '
          f'{result["own_rate_hz"] / nominal_hz:.4f}; the recorder loses frames while it is '
          f'stalled past its socket buffer)')
    if result['faults']:
        print(f'  faults during the run: {result["faults"]} (first: {result["first_fault"]})')


def report_load(label: str, result: Dict[str, float]) -> None:
    """Print the bus load per cycle and at 500 Hz / 1 kHz against 1 Mbit/s."""
    per_cycle = result['bits_per_cycle']
    print(f'{label}: {result["frames_per_cycle"]:.2f} frames/cycle, {per_cycle:.1f} bits/cycle '
          f'on the wire ({result["bits_per_cycle_unstuffed"]:.1f} without stuff bits)')
    for rate in (500.0, 1000.0):
        load = per_cycle * rate / BUS_CAPACITY_BPS
        print(f'  at {rate:6.0f} Hz: {per_cycle * rate / 1e3:7.1f} kbit/s = {load * 100:5.1f} % '
              f'of 1 Mbit/s{"  (over capacity)" if load > 1 else ""}')


def main(argv: Optional[List[str]] = None) -> int:
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='recording time per run')
    parser.add_argument('--sustain', type=float, default=60.0,
                        help='recording time of the sustained 1 kHz run (0: skip it)')
    args = parser.parse_args(argv)
    set_switch_interval(load_servo_config('servo_sim').python_switch_interval)  # as ppm-servo
    fifo = can_use_fifo()
    print(f'servo benchmark: 3 fake drives (own process) + DriveSystem on ppm_ipc, '
          f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}, SCHED_FIFO '
          f'{"permitted" if fifo else "not permitted (needs CAP_SYS_NICE)"}')
    priorities = (0, FIFO_PRIORITY) if fifo else (0,)
    results: Dict[tuple, Dict[str, float]] = {}

    def measure(label: str, key: tuple, run: Callable[[], Dict[str, float]],
                hz: float, target: float) -> None:
        results[key] = run()
        report_cycle(label, results[key], hz, target)

    for hz in (500.0, 1000.0):
        for priority in priorities:
            target = TARGET_P99_FIFO_S if priority else TARGET_P99_NORMAL_S
            for loaded in (False, True):
                label = (f'{hz:g} Hz, cycle process, {"SCHED_FIFO" if priority else "normal"}'
                         f', {"rclpy-loaded" if loaded else "idle"} driver process')
                measure(label, (hz, priority, loaded, True),
                        lambda: run_cycle(sim_config(1.0 / hz, priority), args.seconds,
                                          loaded, fakes_priority(priority)), hz, target)
    for loaded in (False, True):
        label = (f'500 Hz, cycle THREAD in the driver process, normal, '
                 f'{"rclpy-loaded" if loaded else "idle"}')
        measure(label, (500.0, 0, loaded, False),
                lambda: run_cycle(sim_config(0.002, 0, process=False), args.seconds, loaded, 0),
                500.0, TARGET_P99_NORMAL_S)
    if args.sustain > 0:
        priority = priorities[-1]
        measure(f'1 kHz sustained {args.sustain:g} s, cycle process, '
                f'{"SCHED_FIFO" if priority else "normal"}, rclpy-loaded', ('sustain',),
                lambda: run_cycle(sim_config(0.001, priority), args.sustain, True,
                                  fakes_priority(priority)),
                1000.0, TARGET_P99_FIFO_S if priority else TARGET_P99_NORMAL_S)
    print()
    report_load('bus load, RPDO1 + SYNC + TPDO1 + TPDO2 (velocity)', results[(500.0, 0, False,
                                                                             True)])
    lean = run_cycle(sim_config(0.002, 0, velocity_pdo=False), min(args.seconds, 3.0), False, 0)
    report_load('bus load without the velocity TPDO2', lean)
    print()
    period = load_servo_config('servo_sim').heartbeat_period
    latency = heartbeat_detection()
    if latency is None:
        print('heartbeat loss: not detected within 5 s')
    else:
        print(f'heartbeat loss detected {latency:.3f} s after the drive went silent = '
              f'{latency / period:.2f} heartbeat periods (allowed: 3; ratio '
              f'{latency / (3 * period):.2f})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
