"""The servo scenarios on a real SocketCAN vcan0, driver and fake drives in separate processes.

``pytest -m vcan`` runs these: natively where the kernel has vcan, else inside the QEMU guest
of tools/vcan_vm.py (the ``vcan`` fixture of test/conftest.py skips with the reason when
neither works).  All scenarios run in one invocation of vcan_scenarios.py (one fake drive
process with the strict drive profile, one DriveSystem per scenario); the tests below check
its result per scenario.
"""

import json
import pathlib
import sys

import pytest

from .vcan_scenarios import SCENARIOS

SCRIPT = pathlib.Path(__file__).resolve().with_name('vcan_scenarios.py')
#: Time scale of the scenarios: the QEMU guest (TCG) is several times slower than a host.
TIME_SCALE = {'native': 1.5, 'qemu': 5.0}
#: SYNC period [s]: in the guest every frame costs many times more CPU, so cycle slowly.
CYCLE_TIME_S = {'native': 0.002, 'qemu': 0.2}
#: Bound of the whole run inside the guest [s] (generous: TCG emulation is slow).
RUN_TIMEOUT_S = 900.0


@pytest.fixture(scope='module')
def vcan_results(vcan) -> dict:
    """Run every scenario once on vcan0; return the parsed JSON result line."""
    scale = TIME_SCALE.get(vcan.mode, TIME_SCALE['qemu'])
    cycle = CYCLE_TIME_S.get(vcan.mode, CYCLE_TIME_S['qemu'])
    result = vcan.run([sys.executable, str(SCRIPT), *sorted(SCENARIOS), '--interface',
                       'socketcan', '--channel', vcan.channel, '--time-scale', str(scale),
                       '--cycle-time', str(cycle), '--profile', 'strict'],
                      timeout=RUN_TIMEOUT_S)
    lines = [line for line in result.stdout.splitlines() if line.startswith('{')]
    assert lines, f'no result line (exit {result.returncode}): {result.stderr[-3000:]}'
    return json.loads(lines[-1])


@pytest.mark.vcan
@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_scenario_on_vcan(vcan_results: dict, name: str) -> None:
    """Each scenario passes with the fake drives in their own process on vcan0."""
    assert vcan_results['interface'] == 'socketcan'
    assert vcan_results['profile'] == 'strict'        # the fakes as strict as real drives
    scenario = vcan_results['scenarios'][name]
    failed = [key for key, value in scenario['checks'].items() if not value]
    assert scenario['ok'], (failed, scenario['details'])


@pytest.mark.vcan
def test_kernel_carried_the_expected_frames(vcan_results: dict) -> None:
    """Through the kernel: NMT, SDO, PDO, SYNC, EMCY and heartbeat COB-IDs, nothing else."""
    checks = vcan_results['scenarios']['frames']['checks']
    for key in ('sync_empty', 'master_heartbeat', 'emcy_node2', 'only_expected_cob_ids',
                'rpdo1_1', 'tpdo1_2', 'tpdo2_3', 'sdo_device_type_answer_1', 'nmt_start_3'):
        assert checks[key], key
