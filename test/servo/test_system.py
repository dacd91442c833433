"""DriveSystem against fake drives on the virtual bus: bring-up, PDOs, SYNC, limits, boot."""

import dataclasses
import os
import struct
import sys
import threading
import time

import pytest

from ppm_driver.fake_drives import FakeDriveSet, FaultKind
from ppm_driver.servo import (BusError, DriveError, DriveSystem, DriveTimeoutError, LimitError,
                              load_servo_config, ServoConfig, State)
from ppm_driver.servo.cycle import in_thread
from ppm_driver.cia402.emcy import EMCY_HEARTBEAT_ERROR
from support.can_capture import Capture, wait_until
from support.realtime import fifo_permitted
from .vcan_scenarios import NODE_IDS, run_scenarios, SCENARIOS, TEST_TIME_SCALE


def states(system: DriveSystem) -> list:
    """Return the CiA 402 state names of the three axes."""
    return [axis.state for axis in system.status().axes]


def rpdo_targets(capture: Capture, node_id: int) -> list:
    """Return the target positions [counts] of every RPDO1 sent to ``node_id``."""
    return [struct.unpack('<Hl', data)[1] for can_id, data, *_ in capture.frames()
            if can_id == 0x200 + node_id]


@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_scenario_on_virtual_bus(name: str) -> None:
    """The vcan scenarios pass on the in-process virtual bus too (SYNC cycle as a thread)."""
    result = run_scenarios([name], 'virtual', f'ppm-scenario-{name}', TEST_TIME_SCALE)
    scenario = result['scenarios'][name]
    failed = [key for key, value in scenario['checks'].items() if not value]
    assert scenario['ok'] and result['ok'], (failed, scenario['details'])


@pytest.fixture(scope='module')
def ipc_results() -> dict:
    """Run every scenario once on ppm_ipc: fakes, SYNC cycle and driver in three processes."""
    return run_scenarios(sorted(SCENARIOS), 'ppm_ipc', f'ppm-scenarios-{os.getpid()}',
                         TEST_TIME_SCALE)


@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_scenario_across_processes(ipc_results: dict, name: str) -> None:
    """The vcan scenarios pass with fakes, SYNC cycle and driver in three processes (ppm_ipc).

    That is what ``bringup --sim`` runs where there is no vcan.
    """
    scenario = ipc_results['scenarios'][name]
    failed = [key for key, value in scenario['checks'].items() if not value]
    assert scenario['ok'], (failed, scenario['details'])


def test_open_leaves_the_process_switch_interval_alone(config: ServoConfig,
                                                       fakes: FakeDriveSet) -> None:
    """python_switch_interval is the entry points' to apply, not the library's."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(0.0123)
    drive_system = DriveSystem(dataclasses.replace(config, python_switch_interval=0.0005))
    try:
        drive_system.open()
        drive_system.configure()
        assert sys.getswitchinterval() == pytest.approx(0.0123)
    finally:
        drive_system.close()
        sys.setswitchinterval(before)


def test_configure_enable_disable(system: DriveSystem, config: ServoConfig) -> None:
    """Configure ends in SWITCHED ON; enable -> OPERATION ENABLED; disable -> SWITCHED ON."""
    assert states(system) == [State.SWITCHED_ON.value] * 3
    assert all(axis.nmt_state == 'OPERATIONAL' for axis in system.status().axes)
    system.enable()
    assert states(system) == [State.OPERATION_ENABLED.value] * 3
    system.disable()
    assert states(system) == [State.SWITCHED_ON.value] * 3
    assert not system.faulted


def test_positions_follow_the_reversed_axis(enabled: DriveSystem, fakes: FakeDriveSet) -> None:
    """Metres go through the scaling once: y2 (direction -1) counts down as it moves up."""
    start = enabled.actual_positions()
    goal = [p + 0.004 for p in start]
    moving = []
    for step in range(1, 41):
        enabled.wait_for_cycle(1.0)
        enabled.send_setpoints([s + (g - s) * step / 40 for s, g in zip(start, goal)])
        if step > 10:
            moving.append(enabled.actual_velocities())
    assert wait_until(lambda: all(abs(a - g) < 1e-5 for a, g in
                                  zip(enabled.actual_positions(), goal)), 2.0)
    assert [fakes[n].position for n in NODE_IDS] == [4000, -4000, 4000]
    # Mid-move every axis moves towards +y in metres, whatever its counting direction.
    assert all(v > 0 for v in moving[len(moving) // 2])
    assert wait_until(lambda: all(abs(v) < 1e-6 for v in enabled.actual_velocities()), 2.0)


def test_sync_producer_period_and_frame_count(system: DriveSystem, capture: Capture,
                                              config: ServoConfig) -> None:
    """The SYNC producer runs at the configured period; frames counted with wide bounds.

    Not a timing test: the count only has to show that SYNC is produced periodically
    (between a quarter and 1.5 times the nominal number over the window).
    """
    assert system.sync_running and system.sync_period == config.cycle_time
    before = sum(1 for can_id, *_ in capture.frames() if can_id == 0x080)
    window = 1.0
    time.sleep(window)
    after = sum(1 for can_id, *_ in capture.frames() if can_id == 0x080)
    nominal = window / config.cycle_time
    assert 0.25 * nominal <= after - before <= 1.5 * nominal
    system.stop_sync()
    time.sleep(0.05)
    stopped = sum(1 for can_id, *_ in capture.frames() if can_id == 0x080)
    time.sleep(0.2)
    assert sum(1 for can_id, *_ in capture.frames() if can_id == 0x080) == stopped


def test_setpoint_beyond_limit_never_reaches_the_bus(enabled: DriveSystem, capture: Capture,
                                                     config: ServoConfig) -> None:
    """A setpoint past a software limit raises LimitError and no RPDO ever carries it."""
    axis = config.axes[0]
    beyond = axis.upper_limit + 0.001
    with pytest.raises(LimitError, match='y1'):
        enabled.send_setpoints([beyond, 0.0, 0.0])
    enabled.wait_for_cycle(1.0, cycles=5)
    limit_counts = axis.scaling.position_to_counts(axis.upper_limit)
    targets = rpdo_targets(capture, axis.node_id)
    assert targets and max(targets) <= limit_counts
    assert axis.scaling.position_to_counts(beyond) not in targets
    assert not enabled.faulted


@pytest.mark.parametrize('setpoints, message', [
    ([0.0, 0.0], 'expected 3'), ([0.0, float('nan'), 0.0], 'y2'),
    (['a', 0.0, 0.0], 'numbers'), ([0.1, 0.0, 0.0], 'jumps')])
def test_bad_setpoints_refused(enabled: DriveSystem, capture: Capture, setpoints: list,
                               message: str) -> None:
    """Wrong count, non-finite, non-numeric or a jump: LimitError, targets unchanged."""
    with pytest.raises(LimitError, match=message):
        enabled.send_setpoints(setpoints)
    enabled.wait_for_cycle(1.0, cycles=3)
    assert set(rpdo_targets(capture, 1)) == {0}


def test_setpoints_need_enable(system: DriveSystem) -> None:
    """Configured but not enabled: setpoints are refused with a DriveError."""
    with pytest.raises(DriveError, match='not enabled'):
        system.send_setpoints([0.0, 0.0, 0.0])


def test_homing_to_offset(channel: str, capture: Capture, config: ServoConfig) -> None:
    """Homing (method 17, switch search) ends SWITCHED ON, in mode 8, at the home offset."""
    axes = list(config.axes)
    axes[0] = dataclasses.replace(axes[0], homing_method=17, homing_offset=0.05,
                                  homing_speed=0.05)
    homing_config = dataclasses.replace(config, axes=tuple(axes), homing_required=True)
    with FakeDriveSet(channel, NODE_IDS, initial_positions={1: -960_000}) as fakes, \
            DriveSystem(homing_config) as system:
        system.configure()
        with pytest.raises(DriveError, match='not homed'):
            system.enable()
        system.home()
        status = system.status()
        assert [a.state for a in status.axes] == [State.SWITCHED_ON.value] * 3
        assert all(a.homed and a.mode == 8 for a in status.axes)
        assert system.actual_positions()[0] == pytest.approx(0.05)
        assert fakes[1].physical_position == pytest.approx(fakes[1].home_switch)
        system.enable()
        assert states(system) == [State.OPERATION_ENABLED.value] * 3


def test_late_booting_drive_is_picked_up(channel: str, capture: Capture,
                                         config: ServoConfig) -> None:
    """A drive booting after configure() gave up is configured on its boot-up message."""
    quick = dataclasses.replace(config, timeouts=dataclasses.replace(config.timeouts, boot=0.5))
    with FakeDriveSet(channel, NODE_IDS) as fakes, DriveSystem(quick) as system:
        fakes.inject_fault(3, FaultKind.SLOW_BOOT, delay=1.5)
        with pytest.raises(DriveTimeoutError) as raised:
            system.configure()
        assert raised.value.node_id == 3
        assert states(system)[:2] == [State.SWITCHED_ON.value] * 2
        system.wait_configured(5.0 * TEST_TIME_SCALE)
        assert states(system) == [State.SWITCHED_ON.value] * 3
        system.enable()
        assert states(system) == [State.OPERATION_ENABLED.value] * 3


def test_rebooted_drive_is_a_fault_then_reconfigured(enabled: DriveSystem,
                                                     fakes: FakeDriveSet) -> None:
    """A drive rebooting mid-operation stops all axes and comes back SWITCHED ON."""
    fakes[2].power_cycle()
    assert wait_until(lambda: enabled.faulted, 2.0)
    assert any('rebooted' in str(f) and f.node_id == 2 for f in enabled.faults())
    enabled.wait_configured(5.0)
    enabled.reset_fault()
    assert states(enabled) == [State.SWITCHED_ON.value] * 3
    enabled.enable()
    assert states(enabled) == [State.OPERATION_ENABLED.value] * 3


def test_missing_bus_gives_bus_error(config: ServoConfig) -> None:
    """No such CAN interface: open() raises BusError, nothing half-open remains."""
    system = DriveSystem(config.with_bus('socketcan', 'ppmnosuch0'))
    with pytest.raises(BusError, match='ppmnosuch0'):
        system.open()
    with pytest.raises(BusError, match='not open'):
        system.configure()


def test_drives_stop_when_the_master_dies(enabled: DriveSystem, fakes: FakeDriveSet,
                                          config: ServoConfig) -> None:
    """Without the master's heartbeat (0x1016) every drive faults itself (EMCY 0x8130)."""
    enabled.close()
    assert wait_until(lambda: all(d.state is State.FAULT for d in fakes),
                      3 * config.drive_consumer_timeout + 1.0)
    assert all(d.error_code == EMCY_HEARTBEAT_ERROR for d in fakes)


def test_probe_changes_nothing(channel: str, capture: Capture, config: ServoConfig) -> None:
    """probe() reads every drive by SDO and sends no NMT, SYNC or PDO."""
    with FakeDriveSet(channel, NODE_IDS) as fakes, DriveSystem(config) as system:
        assert fakes.wait_booted(2.0)
        probes = system.probe()
        assert [p.reachable for p in probes] == [True] * 3
        assert all(p.device_type == 0x00020192 and p.error is None for p in probes)
        assert all(p.state == State.SWITCH_ON_DISABLED.value for p in probes)
    sent = {can_id for can_id, *_ in capture.frames()}
    assert not sent & {0x000, 0x080, 0x201, 0x202, 0x203}


def test_reset_with_nothing_latched_leaves_a_moving_cell_alone(enabled: DriveSystem,
                                                               capture: Capture) -> None:
    """reset_fault() without a fault: still OPERATION ENABLED, same controlword, no stop."""
    start = enabled.actual_positions()
    for step in range(1, 21):
        enabled.wait_for_cycle(1.0)
        enabled.send_setpoints([p + 0.0002 * step for p in start])
        if step == 10:
            capture.restart()
            enabled.reset_fault()
    assert states(enabled) == [State.OPERATION_ENABLED.value] * 3
    words = {struct.unpack('<Hl', data)[0] for can_id, data, *_ in capture.frames()
             if can_id in (0x201, 0x202, 0x203)}
    assert words == {0x000F} and not enabled.faulted


def test_homing_on_the_current_position_ends_at_the_home_offsets(
        channel: str, config: ServoConfig) -> None:
    """Methods 35 and 37 (also on the reversed y2): each axis reads its homing_offset."""
    offsets = (0.1, -0.2, 0.3)
    axes = tuple(dataclasses.replace(axis, homing_method=method, homing_offset=offset)
                 for axis, method, offset in zip(config.axes, (35, 37, 35), offsets))
    start = {1: 10_000, 2: -20_000, 3: 30_000}
    with FakeDriveSet(channel, NODE_IDS, initial_positions=start) as fakes, \
            DriveSystem(dataclasses.replace(config, axes=axes, homing_required=True)) as system:
        system.configure()
        system.home()
        assert system.actual_positions() == pytest.approx(offsets, abs=1e-6)
        assert [fakes[n].physical_position for n in NODE_IDS] == [10_000, -20_000, 30_000]
        assert fakes[2].parameter(0x607C) == 200_000       # -0.2 m on a reversed axis
        system.enable()
        assert states(system) == [State.OPERATION_ENABLED.value] * 3


def test_shipped_sim_config_works_with_only_its_channel_changed(channel: str) -> None:
    """servo_sim as shipped (ppm_ipc, the cell's timing, the cycle process) drives the fakes.

    On a channel of this test's own: the shipped ``ppm_sim`` may be in use by another run.
    """
    config = load_servo_config('servo_sim').with_bus(channel=channel)
    assert config.interface == 'ppm_ipc'
    with FakeDriveSet(config.channel, NODE_IDS, interface=config.interface) as fakes, \
            DriveSystem(config) as system:
        system.configure()
        system.enable()
        start = system.actual_positions()
        for step in range(1, 51):
            system.wait_for_cycle(1.0)
            system.send_setpoints([p + 0.0001 * step for p in start])
        assert wait_until(lambda: abs(fakes[1].position - 5000) <= 5, 2.0)
        assert system.status().cycle_process
        system.disable()
        assert not system.faulted


def test_late_cycles_never_send_two_syncs_within_half_a_period(
        monkeypatch: pytest.MonkeyPatch, enabled: DriveSystem, capture: Capture,
        config: ServoConfig) -> None:
    """Every 10th cycle overruns by 0.7 periods: the SYNC after it is skipped, not sent."""
    original = in_thread.CycleThread._send
    calls = [0]

    def slow_rpdo(self, cob_id: int, data: bytes) -> None:
        if cob_id & 0x780 == 0x200:
            calls[0] += 1
            if calls[0] % 30 == 0:             # once every 10 cycles (3 drives)
                time.sleep(1.7 * config.cycle_time)
        original(self, cob_id, data)

    monkeypatch.setattr(in_thread.CycleThread, '_send', slow_rpdo)
    capture.restart()
    overruns = enabled.status().cycle_overruns
    time.sleep(1.0)
    monkeypatch.undo()
    stamps = [f.timestamp for f in capture.frames() if f.can_id == 0x080]
    assert len(stamps) > 50
    assert min(b - a for a, b in zip(stamps, stamps[1:])) >= 0.5 * config.cycle_time
    assert enabled.status().cycle_overruns > overruns


def test_receive_and_supervisor_threads_take_the_master_priority(channel: str) -> None:
    """master_thread_priority: the CAN receive and supervisor threads run at SCHED_FIFO."""
    if not fifo_permitted():
        pytest.skip('SCHED_FIFO is not permitted here (no CAP_SYS_NICE)')
    config = dataclasses.replace(load_servo_config('servo_sim').with_bus(channel=channel),
                                 master_thread_priority=7)
    with FakeDriveSet(config.channel, NODE_IDS, interface=config.interface), \
            DriveSystem(config) as system:
        system.configure()
        realtime = {thread.name for thread in threading.enumerate()
                    if thread.native_id is not None
                    and os.sched_getscheduler(thread.native_id) == os.SCHED_FIFO
                    and os.sched_getparam(thread.native_id).sched_priority == 7}
    assert any('supervis' in name for name in realtime), realtime
    assert any('notifier' in name.lower() for name in realtime), realtime
    assert threading.current_thread().name not in realtime
