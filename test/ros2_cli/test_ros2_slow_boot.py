"""A drive that boots late (issue 9, item 6): configure keeps its promise to pick it up.

Drive 2 boots 5 s after each NMT reset (``_sim.slow_boot_delay``), well beyond the boot
timeout (2 s). ``configure`` then ends in inactive with a warning naming the drive; enable is
refused while it is missing, and works once it has booted and been configured, without
another configure.
"""

import time

import pytest

from .conftest import ROS2, ros2, wait_for_nodes

NAMESPACE = '/late'
NODE = f'{NAMESPACE}/servo_interface'
BOOT_DELAY = 5.0


@pytest.fixture(scope='module')
def node(start_process):
    """servo_interface on its own, simulated, unconfigured."""
    process = start_process([str(ROS2), 'run', 'ppm_driver', 'servo_interface', '--ros-args',
                             '-r', f'__ns:={NAMESPACE}', '-p', 'sim.enabled:=true'],
                            ready='drives y1=node 1')
    wait_for_nodes([NODE])
    return process


def test_a_late_drive_is_configured_when_it_boots(node):
    """Configure: inactive and a warning; enable refused, then accepted after the boot."""
    injected = ros2(f'ros2 service call {NAMESPACE}/sim/inject_fault '
                    'ppm_interfaces/srv/InjectFault '
                    f'"{{node_id: 2, kind: slow_boot}}"')
    assert 'success=True' in injected.stdout, injected.stdout
    started = time.monotonic()
    assert 'Transitioning successful' in ros2(f'ros2 lifecycle set {NODE} configure').stdout
    assert ros2(f'ros2 lifecycle get {NODE}').stdout.startswith('inactive')
    assert 'configured without every drive' in node.log()
    assert 'y2 (node 2)' in node.log().split('configured without every drive')[-1]
    refused = ros2(f'ros2 service call {NAMESPACE}/enable std_srvs/srv/Trigger').stdout
    if time.monotonic() - started < BOOT_DELAY:
        assert 'success=False' in refused, refused
    assert node.wait_for_log('y2 (node 2) configured', 30.0), node.log()[-2000:]
    enabled = ros2(f'ros2 service call {NAMESPACE}/enable std_srvs/srv/Trigger').stdout
    assert 'success=True' in enabled, enabled
    assert ros2(f'ros2 lifecycle get {NODE}').stdout.startswith('active')
