"""Before a node goes away: its reliable publishers' last messages reach their subscribers.

A reliable DDS writer keeps each message until every matched reader has acknowledged
it, and resends what a reader missed. Destroying the writer drops what is still
unacknowledged, and nobody is told: a recorder that lagged behind a publisher stopped at
the same moment (Ctrl-C to a whole launch, or a runner stopping its nodes together)
would end its file without the publisher's last messages and count none of them lost.
So a node that stops waits, bounded, for its subscribers' acknowledgements first
(``rcl_publisher_wait_for_all_acked``), and says which topics it gave up on.
"""
from __future__ import annotations

import time

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

# a reader acknowledges, and asks for what it missed, in answer to the writer's heartbeat:
# every 3 s by Fast DDS's default (one period and a margin here), every 0.1 s with the
# package's profiles (config/fastdds_*.xml, chosen in node_support.choose_dds_transport)
FLUSH_TIMEOUT_S = 4.0


def flush_publishers(node: Node, timeout_s: float = FLUSH_TIMEOUT_S) -> list[str]:
    """Wait until every message ``node``'s reliable publishers sent is acknowledged by
    their subscribers, ``timeout_s`` at most for all of them together.

    Returns:
        The topics whose messages were not all acknowledged in time (a slow subscriber,
        or one that vanished without the middleware noticing yet).
    """
    deadline = time.monotonic() + timeout_s
    unacknowledged = []
    for publisher in list(node.publishers):
        if publisher.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            continue  # best effort: nothing is resent, nothing to wait for
        if publisher.get_subscription_count() == 0:
            continue
        remaining_s = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(nanoseconds=int(remaining_s * 1e9))):
            unacknowledged.append(publisher.topic_name)
    return unacknowledged
