"""End-to-end harness: node processes under test, and a supervisor rclpy node in the test process.

The nodes run as subprocesses (``sys.executable -m ppm_driver.nodes.<module>``) and inherit
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and this run's ROS_DOMAIN_ID from test/conftest.py. The
test process talks to them through real DDS with one rclpy context and ONE persistent executor
spinning in a background thread (building an executor per call costs ~20 ms here).
"""

import contextlib
import threading
import time
import uuid
from typing import Any, Callable, Dict, Iterator, List

import pytest
import rclpy
from rclpy.action import ActionClient
from rclpy.exceptions import InvalidHandle
from rclpy.executors import MultiThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from support.processes import node_command, NodeProcess

#: How long a node process may take to offer its services (DDS discovery + imports) [s].
STARTUP_TIMEOUT = 40.0
#: Default timeout of one service call [s].
CALL_TIMEOUT = 10.0
#: Pause after a client first sees its server [s]. Discovery is not symmetric: the client may
#: see the server before the server has matched the client's response reader, and a request
#: sent in that window is answered into the void (a known DDS race, worst on a loaded machine).
DISCOVERY_SETTLE = 1.0


class Recorder:
    """Keeps the latest messages received on one topic (thread-safe, at most 2 x KEPT).

    A module-long recording must not grow without bound: every message kept is live for the
    garbage collector, and a test process that slows down takes in DDS backlogs.
    """

    KEPT = 3000

    def __init__(self) -> None:
        self.messages: List[Any] = []
        self._dropped = 0            # messages forgotten before messages[0]
        self._condition = threading.Condition()

    def __call__(self, message: Any) -> None:
        """Keep ``message`` (the subscription callback)."""
        with self._condition:
            self.messages.append(message)
            if len(self.messages) > 2 * self.KEPT:
                del self.messages[:self.KEPT]
                self._dropped += self.KEPT
            self._condition.notify_all()

    def clear(self) -> None:
        """Forget what was received."""
        with self._condition:
            self._dropped += len(self.messages)
            self.messages.clear()

    def latest(self) -> Any:
        """Return the last message (None before the first)."""
        with self._condition:
            return self.messages[-1] if self.messages else None

    def wait_for(self, predicate: Callable[[Any], bool], timeout: float) -> Any:
        """Return the first message (old or new) satisfying ``predicate``; None on timeout."""
        deadline = time.monotonic() + timeout
        with self._condition:
            checked = self._dropped      # messages looked at, counted from the first ever
            while True:
                for message in self.messages[max(0, checked - self._dropped):]:
                    if predicate(message):
                        return message
                checked = self._dropped + len(self.messages)
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._condition.wait(remaining)


def wait_future(future, timeout: float):
    """Block until an rclpy future is done (the background executor completes it)."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout):
        raise TimeoutError(f'no answer within {timeout} s')
    return future.result()


class Supervisor:
    """A client node in the test process: service calls, action goals, topic recorders."""

    def __init__(self, executor: MultiThreadedExecutor, namespace: str) -> None:
        self.namespace = namespace
        self.node = rclpy.create_node(f'supervisor_{uuid.uuid4().hex[:8]}', namespace=namespace)
        self._executor = executor
        self._clients: Dict[str, Any] = {}
        self._actions: Dict[str, ActionClient] = {}
        executor.add_node(self.node)

    def client(self, service_type, name: str):
        """Return a (cached) service client."""
        if name not in self._clients:
            self._clients[name] = self.node.create_client(service_type, name)
        return self._clients[name]

    def wait_for_service(self, service_type, name: str, timeout: float = STARTUP_TIMEOUT):
        """Wait until ``name`` is offered (and DISCOVERY_SETTLE); fail the test otherwise."""
        if not self.client(service_type, name).wait_for_service(timeout_sec=timeout):
            pytest.fail(f'service {name} not offered within {timeout} s')
        time.sleep(DISCOVERY_SETTLE)

    def call(self, service_type, name: str, request=None, timeout: float = CALL_TIMEOUT):
        """Call a service and return its response."""
        client = self.client(service_type, name)
        return wait_future(client.call_async(request or service_type.Request()), timeout)

    def action(self, action_type, name: str) -> ActionClient:
        """Return a (cached) action client, after its server is there."""
        if name not in self._actions:
            client = ActionClient(self.node, action_type, name)
            if not client.wait_for_server(timeout_sec=STARTUP_TIMEOUT):
                pytest.fail(f'action {name} not offered within {STARTUP_TIMEOUT} s')
            time.sleep(DISCOVERY_SETTLE)
            self._actions[name] = client
        return self._actions[name]

    def send_goal(self, action_type, name: str, goal, feedback=None,
                  timeout: float = CALL_TIMEOUT, expect_accepted: bool = True):
        """Send an action goal; return its goal handle (accepted unless told otherwise)."""
        handle = wait_future(self.action(action_type, name).send_goal_async(
            goal, feedback_callback=feedback), timeout)
        if expect_accepted:
            assert handle.accepted, f'goal for {name} not accepted'
        return handle

    @staticmethod
    def result(handle, timeout: float = 60.0):
        """Wait for a goal's end; return (status, result)."""
        answer = wait_future(handle.get_result_async(), timeout)
        return answer.status, answer.result

    @staticmethod
    def cancel(handle, timeout: float = CALL_TIMEOUT):
        """Request the cancellation of a goal and wait for the answer."""
        return wait_future(handle.cancel_goal_async(), timeout)

    def record(self, message_type, topic: str, depth: int = 100) -> Recorder:
        """Subscribe to ``topic`` and return the recorder of what arrives."""
        recorder = Recorder()
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(message_type, topic, recorder, qos)
        return recorder

    @contextlib.contextmanager
    def recording(self, message_type, topic: str, depth: int = 100) -> Iterator[Recorder]:
        """Record ``topic`` for a ``with`` block only (topics few tests look at)."""
        recorder = Recorder()
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        subscription = self.node.create_subscription(message_type, topic, recorder, qos)
        try:
            yield recorder
        finally:
            self.node.destroy_subscription(subscription)

    def close(self) -> None:
        """Remove the node from the executor and destroy it."""
        for client in self._actions.values():
            client.destroy()
        self._executor.remove_node(self.node)
        self.node.destroy_node()


@pytest.fixture(scope='session')
def ros_context():
    """Initialise rclpy once for the test process."""
    rclpy.init()
    yield
    rclpy.try_shutdown()


def spin_past_destroyed_entities(executor: MultiThreadedExecutor) -> None:
    """Run ``executor.spin()`` until the executor shuts down, also past InvalidHandle.

    A test that destroys a subscription (``Supervisor.recording``) while this thread builds
    its wait set makes rclpy raise InvalidHandle here ("cannot use Destroyable because
    destruction was requested"); this loop keeps the spin thread alive, so the later calls of
    the module are still answered.
    """
    while True:
        try:
            executor.spin()
            return
        except InvalidHandle:
            continue


@pytest.fixture(scope='module')
def ros_executor(ros_context):
    """Yield the rclpy executor of a test module, spinning in a thread.

    One per module, shut down before the module's node processes are stopped: an executor
    left spinning after its nodes were destroyed busy-loops and can starve the main thread of
    the GIL while it waits for a subprocess.
    """
    executor = MultiThreadedExecutor(num_threads=4)
    thread = threading.Thread(target=spin_past_destroyed_entities, args=(executor,),
                              daemon=True)
    thread.start()
    yield executor
    executor.shutdown()
    thread.join(5.0)


@pytest.fixture(scope='module')
def start_node_process(tmp_path_factory):
    """Return a function starting a node module as a subprocess; stops them after the module."""
    started: List[NodeProcess] = []

    def start(module: str, *args: str) -> NodeProcess:
        log = tmp_path_factory.mktemp('node_logs') / f'{module}_{len(started)}.log'
        process = NodeProcess(node_command(module, *args), log)
        started.append(process)
        return process

    yield start
    for process in started:
        process.stop()


@pytest.fixture(scope='module')
def make_supervisor(ros_executor):
    """Return a function making a Supervisor in a namespace; closes them after the module."""
    made: List[Supervisor] = []

    def make(namespace: str) -> Supervisor:
        supervisor = Supervisor(ros_executor, namespace)
        made.append(supervisor)
        return supervisor

    yield make
    for supervisor in made:
        supervisor.close()


@pytest.fixture(scope='module')
def start_bringup(start_node_process):
    """Return a function starting ``bringup --sim --no-demo-cycle ARGS``, drives enabled.

    ``--demo-cycle`` in ARGS replaces ``--no-demo-cycle``.
    """
    def start(*args: str) -> NodeProcess:
        demo = () if '--demo-cycle' in args else ('--no-demo-cycle',)
        process = start_node_process('bringup', '--sim', *demo, *args)
        if not process.wait_for_log('bringup ready', STARTUP_TIMEOUT):
            pytest.fail(f'bringup did not come up:\n{process.log()[-3000:]}')
        if 'drives enabled' not in process.log():
            pytest.fail(f'bringup drives not enabled:\n{process.log()[-3000:]}')
        return process
    return start
