"""What the recorder takes after a stop request (nodes/subscription_drain.py), without ROS:
everything that had reached the middleware before the request, and no more than one after."""
import time

import pytest

from energy_aware_controller.nodes.subscription_drain import take_arrived_before

pytestmark = pytest.mark.core

STOP_NS = 1_000_000


def waiting(received_ns):
    """A ``take`` over messages received at ``received_ns`` (the middleware's queue)."""
    queue = [(f"m{i}".encode(), {"received_timestamp": t}) for i, t in enumerate(received_ns)]
    return lambda: queue.pop(0) if queue else None


def test_everything_waiting_from_before_the_request_is_handled():
    handled = []
    count = take_arrived_before(waiting([10, 20, 30]), handled.append, STOP_NS, time.monotonic() + 5.0)
    assert handled == [b"m0", b"m1", b"m2"] and count == 3


def test_taking_stops_at_the_first_message_received_after_the_request():
    """A publisher still sending at full rate: the first later message is written (it is
    already out of the middleware), the ones behind it are left."""
    handled = []
    take = waiting([10, STOP_NS, STOP_NS + 1, STOP_NS + 2])
    count = take_arrived_before(take, handled.append, STOP_NS, time.monotonic() + 5.0)
    assert handled == [b"m0", b"m1", b"m2"] and count == 3
    assert take() is not None  # m3 is still there


def test_a_queue_that_never_empties_is_left_at_the_deadline():
    endless = lambda: (b"x", {"received_timestamp": 0})  # noqa: E731 - a take that always has one
    handled = []
    start = time.monotonic()
    take_arrived_before(endless, handled.append, STOP_NS, start + 0.05)
    assert handled and time.monotonic() - start < 1.0
