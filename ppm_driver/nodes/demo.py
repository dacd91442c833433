"""The demo sorting cycle of ``bringup``: pick and drop at each destination, through move_to.

It runs only where bringup was told to (``--sim``, or ``--demo-cycle`` on a real cell) and only
once the drives are enabled. Every goal is sent from a callback of the demo node's executor
(rclpy 7.1 stores a goal request only after sending it, so a goal sent from another thread can
lose its response), and registered with the trajectory_streamer as yielding: the demo never
preempts another client's goal. When another client's goal takes over, the demo stops and says
so.
"""

import time
import uuid
from typing import Optional, Sequence

from ppm_interfaces.action import MoveTo
from rclpy.action import ActionClient
from rclpy.node import Node
from unique_identifier_msgs.msg import UUID

from ppm_driver.nodes.params.spec import NODE_OPTIONS

#: Period of the demo's start-up poll [s] (drives enabled, action server matched).
POLL_PERIOD_S = 0.1
#: Pause after the action server is seen, until it has matched this client too [s].
DISCOVERY_SETTLE_S = 0.5
#: Longest wait for the action server once the drives are enabled [s].
SERVER_TIMEOUT_S = 10.0


def sorting_cycle(pick: str, destinations: Sequence[str]) -> tuple:
    """Return the poses of one cycle: pick, then each destination with a pick in between."""
    poses = []
    for destination in destinations:
        poses += [pick, destination]
    return tuple(poses)


class SortingCycle(Node):
    """Runs the sorting cycle once through the move_to action, logging the progress.

    :param streamer: the in-process trajectory_streamer node (its goals yield to others).
    :param poses: named poses to visit in order.
    """

    def __init__(self, streamer, poses: Sequence[str], **kwargs) -> None:
        super().__init__('sorting_cycle', **NODE_OPTIONS, **kwargs)
        self._streamer = streamer
        self._poses = tuple(poses)
        self._client = ActionClient(self, MoveTo, 'move_to')
        self._armed_at: Optional[float] = None
        self._seen_at: Optional[float] = None
        self._index = 0
        self.finished: Optional[bool] = None      # True: done, False: stopped
        self._timer = self.create_timer(POLL_PERIOD_S, self._poll)

    def arm(self) -> None:
        """Start the cycle (call once the drives are enabled); thread-safe."""
        self._armed_at = time.monotonic()

    def _poll(self) -> None:
        if self._armed_at is None or self.finished is not None:
            return
        now = time.monotonic()
        if not self._client.server_is_ready():
            if now - self._armed_at > SERVER_TIMEOUT_S:
                self._stop('move_to not available')
            return
        if self._seen_at is None:
            self._seen_at = now
        if now - self._seen_at < DISCOVERY_SETTLE_S:
            return
        self._timer.cancel()
        self._send()

    def _send(self) -> None:
        name = self._poses[self._index]
        self.get_logger().info(f'sorting cycle {self._index + 1}/{len(self._poses)}: moving to '
                               f'{name!r}')
        goal_uuid = UUID(uuid=list(uuid.uuid4().bytes))
        self._streamer.register_yielding_goal(bytes(goal_uuid.uuid))
        future = self._client.send_goal_async(MoveTo.Goal(named_pose=name), goal_uuid=goal_uuid)
        future.add_done_callback(self._on_goal_response)

    def _on_goal_response(self, future) -> None:
        handle = future.result()
        if not handle.accepted:
            self._stop(f'goal to {self._poses[self._index]!r} rejected')
            return
        handle.get_result_async().add_done_callback(self._on_result)

    def _on_result(self, future) -> None:
        result = future.result().result
        name = self._poses[self._index]
        if result.error_code == MoveTo.Result.SUCCESSFUL:
            self.get_logger().info(f'sorting cycle {self._index + 1}/{len(self._poses)}: at '
                                   f'{name!r} after {result.duration:.3f} s')
            self._index += 1
            if self._index == len(self._poses):
                self.finished = True
                self.get_logger().info('sorting cycle done; serving')
                return
            self._send()
        elif result.error_code == MoveTo.Result.PREEMPTED or (
                result.error_code == MoveTo.Result.REJECTED and 'yields' in result.error_string):
            self._stop('another client took over')
        else:
            self._stop(f'at {name!r}: {result.error_string}')

    def _stop(self, reason: str) -> None:
        self.finished = False
        self._timer.cancel()
        self.get_logger().warning(f'sorting cycle stopped: {reason}')

    def destroy_node(self) -> None:
        """Destroy the action client, then the node."""
        self._client.destroy()
        super().destroy_node()
