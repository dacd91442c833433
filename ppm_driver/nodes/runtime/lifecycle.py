"""A lifecycle node whose transitions are refused cleanly instead of raising.

rclpy 7.1's ``change_state`` service raises ``RCLError: Transition is not registered`` for a
transition that the current state does not offer (``configure`` while active, ``activate``
after a failed configure): the exception ends the executor's thread. :class:`GuardedLifecycleNode`
answers such a request ``success: false`` and logs why, serialises every transition (from the
service, from the node's own code, from other threads) with one lock, and logs an exception of
a transition callback instead of letting rclpy swallow it as a silent ERROR.
"""

import threading
import weakref
from typing import Dict, Tuple

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

#: The public trigger of each transition id (the three shutdown ids share one trigger).
_TRIGGERS = {
    Transition.TRANSITION_CONFIGURE: 'trigger_configure',
    Transition.TRANSITION_CLEANUP: 'trigger_cleanup',
    Transition.TRANSITION_ACTIVATE: 'trigger_activate',
    Transition.TRANSITION_DEACTIVATE: 'trigger_deactivate',
    Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: 'trigger_shutdown',
    Transition.TRANSITION_INACTIVE_SHUTDOWN: 'trigger_shutdown',
    Transition.TRANSITION_ACTIVE_SHUTDOWN: 'trigger_shutdown',
}


class GuardedLifecycleNode(LifecycleNode):
    """LifecycleNode with refused (not raising) invalid transitions and serialised changes."""

    def __init__(self, node_name: str, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._transition_lock = threading.RLock()
        #: Why the last transition callback failed; set by the callbacks, read by
        #: request_transition for its message.
        self.transition_error = ''
        # The lifecycle services live in the node's default (mutually exclusive) group; a
        # reentrant one keeps get_state answering while a long transition (configure) runs.
        # The transition lock serialises the transitions themselves.
        group = ReentrantCallbackGroup()
        for service in (self._service_change_state, self._service_get_state,
                        self._service_get_available_states,
                        self._service_get_available_transitions,
                        self._service_get_transition_graph):
            self.default_callback_group.entities.discard(weakref.ref(service))
            service.callback_group = group
            group.add_entity(service)
        self._service_change_state.callback = self._on_change_state

    @property
    def lifecycle_state(self) -> str:
        """Return the current state's label (rclpy 7 has no public getter)."""
        return self._state_machine.current_state[1]

    def available_transitions(self) -> Dict[str, int]:
        """Return the transitions the current state offers, by label."""
        return {label: transition_id for transition_id, label, *_ in
                self._state_machine.available_transitions}

    def request_transition(self, label: str) -> Tuple[bool, str]:
        """Run the transition ``label`` if the current state offers it; (success, message)."""
        with self._transition_lock:
            state = self.lifecycle_state
            available = self.available_transitions()
            if label not in available:
                return False, (f'transition {label!r} is not available in state {state!r} '
                               f'(available: {", ".join(sorted(available)) or "none"})')
            self.transition_error = ''
            try:
                result = getattr(self, _TRIGGERS[available[label]])()
            except Exception as error:   # noqa: B902 - rcl refuses: report, never raise
                return False, f'transition {label!r} from {state!r} failed: {error}'
            if result == TransitionCallbackReturn.SUCCESS:
                return True, f'{label}: {state} -> {self.lifecycle_state}'
            reason = f': {self.transition_error}' if self.transition_error else ''
            return False, (f'{label} from {state!r} failed{reason}; now '
                           f'{self.lifecycle_state!r}')

    def _on_change_state(self, request: ChangeState.Request,
                         response: ChangeState.Response) -> ChangeState.Response:
        label = request.transition.label
        if not label:
            by_id = {value: key for key, value in self.available_transitions().items()}
            label = by_id.get(request.transition.id, f'id {request.transition.id}')
        response.success, message = self.request_transition(label)
        if response.success:
            self.get_logger().info(f'lifecycle {message}')
        else:
            self.get_logger().warning(f'lifecycle change_state refused: {message}')
        return response
