"""A subscriber for the node benchmark (:mod:`.node_tick`), a process of its own.

``python -m energy_aware_controller.tools.bench.topic_listener TOPIC...``: subscribes to each
of ``effort_commands``, ``joint_states``, ``/clock`` given (sensor-data QoS, taken as
raw bytes, so that the listener costs the publisher a matched reader and nothing more)
and spins until it is stopped.
"""
from __future__ import annotations

import sys


def main(topics: list[str] | None = None) -> int:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    types = {"effort_commands": Float64MultiArray, "joint_states": JointState, "/clock": Clock}
    topics = sys.argv[1:] if topics is None else topics
    unknown = [topic for topic in topics if topic not in types]
    if unknown:
        raise SystemExit(f"topic_listener: unknown topics {unknown}, known {sorted(types)}")
    rclpy.init()
    node = Node("node_tick_listener")
    for topic in topics:
        node.create_subscription(types[topic], topic, lambda message: None, qos_profile_sensor_data, raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except BaseException:  # stopped by a signal: end quietly
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
