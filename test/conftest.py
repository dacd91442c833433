"""Session-wide test settings.

DDS discovery must never leave this machine, and parallel test runs must not see each other:
every test process (and every subprocess it starts, which inherits the environment) uses
loopback-only discovery and a ROS domain of its own.
"""

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))


# --- vcan: a real SocketCAN vcan0, natively or in the QEMU guest of tools/vcan_vm.py ---------

import pytest  # noqa: E402


def pytest_configure(config: pytest.Config) -> None:
    """Register the vcan marker: ``pytest -m vcan`` runs exactly the tests that need vcan0."""
    config.addinivalue_line(
        'markers', 'vcan: needs a real SocketCAN vcan0 (native, or in the QEMU guest of '
                   'tools/vcan_vm.py); skipped with the reason where neither exists')


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test that takes the ``vcan`` fixture as a vcan test, before -m selects."""
    for item in items:
        if 'vcan' in getattr(item, 'fixturenames', ()):
            item.add_marker(pytest.mark.vcan)


@pytest.fixture(scope='session')
def vcan():
    """Yield the session's vcan environment (see test/support/vcan.py), or skip with a reason.

    Native where this host's kernel has (or can create) vcan0, else one QEMU guest booted once
    for the whole session and stopped at its end.
    """
    from support.vcan import open_vcan_environment, VcanUnavailable

    try:
        environment = open_vcan_environment()
    except VcanUnavailable as reason:
        pytest.skip(str(reason))
    try:
        yield environment
    finally:
        environment.close()
