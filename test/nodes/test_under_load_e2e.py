"""End to end under load: a quick stop and the state topics never wait for the goals' planning.

The supervisor floods the cell with slow, far goals (each preempting the one before, every one
planned in full) and solve_ik requests from another thread, then calls ``stop``: the answer must
come while the goals are still pending, every goal ends without success, and joint_states keeps
flowing. And the demo cycle yields to another client's goal.
"""

import threading
import time

import pytest
from action_msgs.msg import GoalStatus
from ppm_interfaces.action import MoveTo
from ppm_interfaces.srv import SolveIK
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from support.messages import stamp_of

#: Goals of the flood.
GOALS = 9
#: Longest pause of joint_states (50 Hz) allowed during the flood [s]: the defect was 33 s.
LONGEST_GAP = 2.0


@pytest.fixture(scope='module')
def loaded(start_bringup, make_supervisor):
    """Start a cell in namespace loaded; return its supervisor."""
    start_bringup('--namespace', 'loaded')
    supervisor = make_supervisor('/loaded')
    supervisor.wait_for_service(Trigger, 'stop')
    supervisor.wait_for_service(SolveIK, 'solve_ik')
    return supervisor


class Flood:
    """solve_ik requests from a thread, IN_FLIGHT at a time (the service queue's depth is 10)."""

    IN_FLIGHT = 8

    def __init__(self, client) -> None:
        self._client = client
        self.answered = self.failed = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            futures = [self._client.call_async(SolveIK.Request(y=0.0, z=0.6, beta=0.0,
                                                               all_modes=True))
                       for _ in range(self.IN_FLIGHT)]
            deadline = time.monotonic() + 30.0
            while not all(f.done() for f in futures) and time.monotonic() < deadline:
                time.sleep(0.002)
            self.answered += sum(f.done() and f.result().success for f in futures)
            self.failed += sum(not (f.done() and f.result().success) for f in futures)

    def stop(self) -> None:
        """End the flood (after the requests in flight)."""
        self._stop.set()
        self._thread.join(60.0)


def test_stop_is_answered_while_a_flood_of_goals_and_requests_is_served(loaded):
    """Nine slowest goals and a solve_ik flood: stop answers while the goals are pending."""
    states = loaded.record(JointState, 'joint_states', depth=1000)
    flood = Flood(loaded.client(SolveIK, 'solve_ik'))
    action = loaded.action(MoveTo, 'move_to')
    goals = [action.send_goal_async(MoveTo.Goal(named_pose=name, velocity_scaling=0.05))
             for name in ('chute_right', 'chute_left') * (GOALS // 2) + ('chute_right',)]
    deadline = time.monotonic() + 30.0
    while not all(goal.done() for goal in goals):
        assert time.monotonic() < deadline, 'the goals were not answered'
        time.sleep(0.01)
    results = [goal.result().get_result_async() for goal in goals]
    stop = loaded.call(Trigger, 'stop', timeout=30.0)
    pending = sum(not result.done() for result in results)
    assert stop.success, stop.message
    assert pending > 0, 'every goal had ended before stop answered: nothing was tested'
    flood.stop()
    assert flood.answered > 0 and flood.failed == 0
    deadline = time.monotonic() + 60.0
    while not all(result.done() for result in results):
        assert time.monotonic() < deadline, 'goals without a result after the stop'
        time.sleep(0.05)
    codes = [result.result().result.error_code for result in results]
    assert MoveTo.Result.SUCCESSFUL not in codes
    stamps = [stamp_of(m) for m in states.messages]
    assert len(stamps) > 10
    assert max(b - a for a, b in zip(stamps, stamps[1:])) < LONGEST_GAP
    assert loaded.call(Trigger, 'enable', timeout=30.0).success


def test_the_demo_cycle_yields_to_another_clients_goal(start_bringup, make_supervisor):
    """A goal sent during the demo runs to its end; the demo stops, saying why."""
    process = start_bringup('--namespace', 'demo', '--demo-cycle', '--speed-scaling', '0.15')
    supervisor = make_supervisor('/demo')
    assert process.wait_for_log("sorting cycle 2/", 60.0), process.log()[-2000:]
    handle = supervisor.send_goal(MoveTo, 'move_to', MoveTo.Goal(named_pose='home'))
    status, result = supervisor.result(handle, 60.0)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_string
    assert process.wait_for_log('sorting cycle stopped: another client took over', 10.0)
    time.sleep(1.0)
    assert 'moving to' not in process.log().split('another client took over')[-1]
