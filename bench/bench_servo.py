"""Servo benchmark: SYNC rate and jitter, bus load, heartbeat-loss detection time.

Three fake drives and the DriveSystem run in this process on python-can's virtual bus, enabled
and streaming setpoints every cycle; a third endpoint records every frame with its send time.

* SYNC: achieved rate and the jitter of the SYNC intervals (p50, p99, max) at 500 Hz: with
  Python's default 5 ms GIL switch interval, with the configured 0.5 ms
  (``python_switch_interval``), and, where permitted, with the cycle thread at SCHED_FIFO;
  target: 500 Hz steady with p99 jitter under 0.5 ms.
* Bus load at 500 Hz and 1 kHz from the frames actually sent: each frame's length on the wire
  with the stuff bits it really needs (identifier, data and CRC known), per cycle, times the
  nominal rate, against 1 Mbit/s; with and without the velocity TPDO.
* Heartbeat loss: time from a drive going silent to the fault, against the 3 heartbeat
  periods the issue allows.

Usage: ``python bench/bench_servo.py [--seconds 5]``.  Prints figures and ratios; asserts
nothing (timing on a shared machine is not a test).
"""

import argparse
import dataclasses
import math
import os
import pathlib
import statistics
import sys
import threading
import time
from typing import Dict, List, Optional

REPO = pathlib.Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import can  # noqa: E402

from ppm_driver.fake_drives import (DEFAULT_PROFILE, FakeDriveSet, FaultKind,  # noqa: E402
                                    PROFILES)
from ppm_driver.servo import (DriveSystem, ServoConfig, ServoError,  # noqa: E402
                              load_servo_config)
from ppm_driver.servo.bus import frame_bits  # noqa: E402

NODE_IDS = (1, 2, 3)
BUS_CAPACITY_BPS = 1_000_000
TARGET_RATE_HZ = 500.0
TARGET_P99_JITTER_S = 0.0005
FIFO_PRIORITY = 50
#: Amplitude [m] and frequency [Hz] of the streamed setpoints.
AMPLITUDE_M = 0.01
FREQUENCY_HZ = 0.5
_CHANNEL_COUNTER = iter(range(1_000_000))
#: Profile of the fake drives (``--profile``).
_PROFILE = {'name': DEFAULT_PROFILE}


class Recorder:
    """A bus endpoint keeping every frame (python-can stamps virtual frames at send time)."""

    def __init__(self, channel: str) -> None:
        self._bus = can.Bus(interface='virtual', channel=channel)
        self._frames: List[can.Message] = []
        self._recording = False
        self._notifier = can.Notifier(self._bus, [self._on_message], timeout=0.1)

    def _on_message(self, msg: can.Message) -> None:
        if self._recording:
            self._frames.append(msg)

    def record(self, seconds: float) -> List[can.Message]:
        """Record for ``seconds`` and return the frames."""
        self._frames = []
        self._recording = True
        time.sleep(seconds)
        self._recording = False
        return list(self._frames)

    def close(self) -> None:
        """Stop."""
        self._notifier.stop(1.0)
        self._bus.shutdown()


def percentile(values: List[float], share: float) -> float:
    """Return the ``share`` quantile (0..1) of ``values`` (nearest rank)."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(share * len(ordered)) - 1))]


#: Python's default GIL switch interval [s] and the one servo_sim.yaml configures.
DEFAULT_SWITCH_INTERVAL_S = 0.005
CONFIGURED_SWITCH_INTERVAL_S = load_servo_config('servo_sim').python_switch_interval


def sim_config(cycle_time: float, priority: int, velocity_pdo: bool = True,
               switch_interval: float = CONFIGURED_SWITCH_INTERVAL_S) -> ServoConfig:
    """Return servo_sim on a fresh virtual channel with the given cycle settings."""
    channel = f'ppm-bench-{os.getpid()}-{next(_CHANNEL_COUNTER)}'
    sys.setswitchinterval(switch_interval)     # as ppm-servo does (the library does not)
    return dataclasses.replace(load_servo_config('servo_sim').with_bus('virtual', channel),
                               cycle_time=cycle_time, cycle_thread_priority=priority,
                               velocity_pdo=velocity_pdo, python_switch_interval=switch_interval)


def run_cycle(config: ServoConfig, seconds: float) -> Dict[str, float]:
    """Enable three fakes, stream setpoints, record ``seconds``; return rate/jitter/load."""
    recorder = Recorder(config.channel)
    fakes = FakeDriveSet(config.channel, NODE_IDS, profile=_PROFILE['name'])
    system = DriveSystem(config)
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
        time.sleep(0.5)                        # settle
        overruns_before = system.status().cycle_overruns
        frames = recorder.record(seconds)
        overruns = system.status().cycle_overruns - overruns_before
        stop.set()
        streamer.join(2.0)
        faults = [str(f) for f in system.faults()]
    finally:
        system.close()
        fakes.close()
        recorder.close()
    syncs = [m.timestamp for m in frames if m.arbitration_id == 0x080]
    intervals = [b - a for a, b in zip(syncs, syncs[1:])]
    jitter = [abs(i - config.cycle_time) for i in intervals]
    span = syncs[-1] - syncs[0] if len(syncs) > 1 else float('nan')
    bits = sum(frame_bits(m) for m in frames if not m.is_error_frame)
    bits_plain = sum(frame_bits(m, stuffing=False) for m in frames if not m.is_error_frame)
    cycles = max(len(syncs), 1)
    return {
        'rate_hz': (len(syncs) - 1) / span if span > 0 else float('nan'),
        'jitter_p50_s': percentile(jitter, 0.50) if jitter else float('nan'),
        'jitter_p99_s': percentile(jitter, 0.99) if jitter else float('nan'),
        'jitter_max_s': max(jitter) if jitter else float('nan'),
        'interval_mean_s': statistics.fmean(intervals) if intervals else float('nan'),
        'interval_min_s': min(intervals) if intervals else float('nan'),
        'overruns': overruns,
        'frames_per_cycle': len(frames) / cycles,
        'bits_per_cycle': bits / cycles,
        'bits_per_cycle_unstuffed': bits_plain / cycles,
        'faults': len(faults),
        'first_fault': faults[0] if faults else '',
    }


def heartbeat_detection(seconds_budget: float = 5.0) -> Optional[float]:
    """Return the time [s] from a drive going silent to the heartbeat/PDO fault."""
    config = sim_config(0.002, 0)
    fakes = FakeDriveSet(config.channel, NODE_IDS, profile=_PROFILE['name'])
    detected: List[float] = []
    try:
        with DriveSystem(config) as system:
            system.configure()
            system.enable()
            system.add_fault_listener(lambda error: detected.append(time.monotonic()))
            silent_at = time.monotonic()
            fakes.inject_fault(2, FaultKind.HEARTBEAT_STOP)
            deadline = silent_at + seconds_budget
            while not detected and time.monotonic() < deadline:
                time.sleep(0.001)
            # The listener runs on the event thread; the fault itself is latched earlier.
            heartbeat_faults = [f for f in system.faults() if 'heartbeat' in str(f)]
            return (detected[0] - silent_at) if detected and heartbeat_faults else None
    finally:
        fakes.close()


def can_use_fifo() -> bool:
    """Return whether this process may use SCHED_FIFO."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True
    except (AttributeError, OSError):
        return False


def report_cycle(label: str, result: Dict[str, float], nominal_hz: float) -> None:
    """Print one cycle measurement with its ratios to the targets."""
    print(f'{label}:')
    print(f'  achieved SYNC rate {result["rate_hz"]:8.1f} Hz  (ratio to {nominal_hz:g} Hz: '
          f'{result["rate_hz"] / nominal_hz:.3f}), overruns {result["overruns"]}')
    print(f'  SYNC interval jitter p50 {result["jitter_p50_s"] * 1e3:.3f} ms, p99 '
          f'{result["jitter_p99_s"] * 1e3:.3f} ms (ratio to 0.5 ms: '
          f'{result["jitter_p99_s"] / TARGET_P99_JITTER_S:.2f}), max '
          f'{result["jitter_max_s"] * 1e3:.3f} ms; shortest interval '
          f'{result["interval_min_s"] * 1e3:.3f} ms (never below half a period)')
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
    parser.add_argument('--seconds', type=float, default=5.0, help='recording time per run')
    parser.add_argument('--profile', choices=sorted(PROFILES), default=DEFAULT_PROFILE,
                        help='profile of the fake drives')
    args = parser.parse_args(argv)
    _PROFILE['name'] = args.profile
    print(f'servo benchmark: 3 fake drives ({args.profile}) + DriveSystem on the virtual bus, '
          f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')
    fifo = can_use_fifo()
    default_gil = run_cycle(sim_config(0.002, 0, switch_interval=DEFAULT_SWITCH_INTERVAL_S),
                            args.seconds)
    report_cycle('500 Hz, normal scheduler, GIL switch interval 5 ms (Python default)',
                 default_gil, TARGET_RATE_HZ)
    normal = run_cycle(sim_config(0.002, 0), args.seconds)
    report_cycle(f'500 Hz, normal scheduler, GIL switch interval '
                 f'{CONFIGURED_SWITCH_INTERVAL_S * 1e3:g} ms (servo_sim.yaml)', normal,
                 TARGET_RATE_HZ)
    if fifo:
        realtime = run_cycle(sim_config(0.002, FIFO_PRIORITY), args.seconds)
        report_cycle(f'500 Hz, cycle thread SCHED_FIFO {FIFO_PRIORITY}, switch interval '
                     f'{CONFIGURED_SWITCH_INTERVAL_S * 1e3:g} ms', realtime, TARGET_RATE_HZ)
    else:
        print('500 Hz with SCHED_FIFO: not permitted here (needs CAP_SYS_NICE)')
    fast = run_cycle(sim_config(0.001, FIFO_PRIORITY if fifo else 0), args.seconds)
    report_cycle('1 kHz' + (f', SCHED_FIFO {FIFO_PRIORITY}' if fifo else ''), fast, 1000.0)
    print()
    report_load('bus load, RPDO1 + SYNC + TPDO1 + TPDO2 (velocity)', normal)
    lean = run_cycle(sim_config(0.002, FIFO_PRIORITY if fifo else 0, velocity_pdo=False),
                     min(args.seconds, 2.0))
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
