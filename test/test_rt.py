"""Real-time settings: the switch interval, SCHED_FIFO, the periodic thread."""

import os
import sys
import threading
import time
from typing import Iterator, List

import pytest

from ppm_driver.rt import PeriodicThread, set_switch_interval, use_realtime_priority


@pytest.fixture
def keep_switch_interval() -> Iterator[float]:
    """Yield the interpreter's switch interval and put it back afterwards."""
    before = sys.getswitchinterval()
    yield before
    sys.setswitchinterval(before)


def test_switch_interval_set(keep_switch_interval: float) -> None:
    """A positive interval is set for the whole interpreter."""
    assert set_switch_interval(0.0005)
    assert sys.getswitchinterval() == pytest.approx(0.0005)
    assert set_switch_interval(0.002)
    assert sys.getswitchinterval() == pytest.approx(0.002)


@pytest.mark.parametrize('seconds', [0.0, -1.0, float('nan')])
def test_switch_interval_zero_leaves_it(keep_switch_interval: float, seconds: float) -> None:
    """0 (the configuration's 'not set'), a negative or no number leave the interval alone."""
    sys.setswitchinterval(0.0123)
    assert not set_switch_interval(seconds)
    assert sys.getswitchinterval() == pytest.approx(0.0123)


def _run_in_thread(priority: int) -> List[object]:
    """Call use_realtime_priority in a fresh thread; return its result and the policy."""
    result: List[object] = []

    def probe() -> None:
        result.append(use_realtime_priority(priority, 'ppm-test-rt'))
        result.append(os.sched_getscheduler(0))

    thread = threading.Thread(target=probe)
    thread.start()
    thread.join(5.0)
    return result


def test_priority_zero_leaves_the_scheduler() -> None:
    """Priority 0: False, the thread stays with the normal scheduler."""
    realtime, policy = _run_in_thread(0)
    assert realtime is False and policy == os.SCHED_OTHER


def test_realtime_priority_says_what_it_got(caplog: pytest.LogCaptureFixture) -> None:
    """Priority 10: True and SCHED_FIFO where permitted, else False and a warning."""
    realtime, policy = _run_in_thread(10)
    if realtime:
        assert policy == os.SCHED_FIFO
    else:
        assert policy == os.SCHED_OTHER
        assert any('ppm-test-rt' in record.getMessage() and 'SCHED_FIFO' in record.getMessage()
                   for record in caplog.records)


def test_periodic_thread_calls_and_reports_errors() -> None:
    """The callback runs every period; an exception is counted and given to on_error."""
    calls: List[float] = []
    errors: List[Exception] = []

    def callback() -> None:
        calls.append(time.perf_counter())
        if len(calls) == 3:
            raise RuntimeError('third call fails')

    thread = PeriodicThread(0.005, callback, 'ppm-test-periodic', on_error=errors.append)
    thread.start()
    deadline = time.monotonic() + 5.0
    while len(calls) < 10 and time.monotonic() < deadline:
        time.sleep(0.005)
    thread.stop()
    assert not thread.running and len(calls) >= 10
    assert thread.errors == 1 and [str(exc) for exc in errors] == ['third call fails']


def test_periodic_thread_needs_a_positive_period() -> None:
    """A period of 0 is refused at construction."""
    with pytest.raises(ValueError, match='period'):
        PeriodicThread(0.0, lambda: None, 'ppm-test-periodic')
