"""When a node that records stops: what the middleware already holds for it is still taken.

A subscription's messages wait in the middleware's reader history until the executor
takes them. A recorder that lags has many waiting when it is asked to stop, and a
reliable publisher counts them delivered (the reader acknowledged them on arrival), so
leaving them there loses them silently. On a stop request the recorder therefore takes,
topic by topic, every message that had arrived before the request (the middleware stamps
each with its reception time) and stops at the first that came after it: a publisher
still sending at full rate cannot hold the stop up.
"""
from __future__ import annotations

import time
from typing import Callable

TakeResult = tuple  # (serialized message bytes, info dict with "received_timestamp" in ns)


def take_arrived_before(take: Callable[[], TakeResult | None], handle: Callable[[bytes], None],
                        stop_request_ns: int, deadline_s: float) -> int:
    """Take messages with ``take`` and pass each to ``handle`` until there is none left,
    one received after ``stop_request_ns`` (system clock, ns; it is handled too, it is
    already out of the middleware) or ``time.monotonic()`` passes ``deadline_s``.

    Returns:
        How many messages were handled.
    """
    handled = 0
    while time.monotonic() < deadline_s:
        taken = take()
        if taken is None:
            break
        data, info = taken
        handle(data)
        handled += 1
        if int(info.get("received_timestamp", 0)) > stop_request_ns:
            break
    return handled


def subscription_taker(subscription) -> Callable[[], TakeResult | None]:
    """A ``take`` for :func:`take_arrived_before` that reads ``subscription`` (an rclpy
    subscription created with ``raw=True``) directly, outside any executor."""

    def take():
        with subscription.handle:
            return subscription.handle.take_message(subscription.msg_type, subscription.raw)

    return take
