"""The node tests' own harness: the background executor outlives destroyed subscriptions."""

import threading
import time
import uuid

import rclpy
from diagnostic_msgs.msg import DiagnosticArray

#: Subscriptions created and destroyed while the executor spins.
CHURN = 250


def test_the_executor_keeps_serving_while_subscriptions_are_destroyed(ros_executor):
    """Supervisor.recording destroys subscriptions under a spinning executor: it goes on."""
    node = rclpy.create_node(f'churn_{uuid.uuid4().hex[:8]}')
    ros_executor.add_node(node)
    publisher = node.create_publisher(DiagnosticArray, 'churn', 10)
    node.create_timer(0.001, lambda: publisher.publish(DiagnosticArray()))   # traffic
    try:
        for _ in range(CHURN):
            subscription = node.create_subscription(DiagnosticArray, 'churn', lambda m: None,
                                                    10)
            time.sleep(0.0005)
            node.destroy_subscription(subscription)
        fired = threading.Event()
        node.create_timer(0.01, fired.set)
        assert fired.wait(10.0), 'the executor stopped running callbacks'
    finally:
        ros_executor.remove_node(node)
        node.destroy_node()
