"""An input the controller node refuses, with the key its log lines are throttled by (ROS-free).

The rules of :mod:`.joint_state_input` and :mod:`.goal_input` raise it; the node counts
the refusal, logs the message (at most once a second per key) and reports it as its last
problem on ``/diagnostics``.
"""
from __future__ import annotations

from ...errors import InputError


class RefusedInput(InputError):
    """``str(exc)`` is the whole log line (``"joint_states refused: ..."``); ``key`` groups
    the lines of one kind of refusal for the throttle."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key
