"""The recorder's QoS: what it subscribes with, and what it stores as the publishers' QoS."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _duration_yaml(duration) -> str:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return f"{{sec: {sec}, nsec: {nsec}}}"


def offered_qos_profiles(publishers) -> str:
    """The publishers' QoS as rosbag2 stores it in a channel's ``offered_qos_profiles``:
    a YAML list with one mapping per publisher, policies as their rmw enum values (the
    graph does not tell history and depth: 3 = unknown, 0)."""
    lines = []
    for info in publishers:
        q = info.qos_profile
        lines += [f"- history: {int(q.history)}", f"  depth: {int(q.depth)}",
                  f"  reliability: {int(q.reliability)}", f"  durability: {int(q.durability)}",
                  f"  deadline: {_duration_yaml(q.deadline)}", f"  lifespan: {_duration_yaml(q.lifespan)}",
                  f"  liveliness: {int(q.liveliness)}",
                  f"  liveliness_lease_duration: {_duration_yaml(q.liveliness_lease_duration)}",
                  f"  avoid_ros_namespace_conventions: {'true' if q.avoid_ros_namespace_conventions else 'false'}"]
    return "\n".join(lines) + ("\n" if lines else "")


def matching_qos(publishers, depth: int) -> QoSProfile:
    """A subscription QoS every one of ``publishers`` (TopicEndpointInfo) can serve;
    ``depth`` 0 = keep all."""
    profiles = [p.qos_profile for p in publishers]
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if depth == 0 else HistoryPolicy.KEEP_LAST, depth=max(depth, 1),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
