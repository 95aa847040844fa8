"""The DDS floor for the closed-loop benchmark: a bare rclpy JointState → Float64MultiArray echo.

``--role echo`` answers every ``bench_state`` with a 7-value ``bench_command``;
``--role ping`` publishes states at ``--rate-hz`` for ``--seconds`` and writes the
same latency log as the sim node (wall times of states sent and answers received).
Both use the EventsExecutor, as the package's nodes do.
"""
from __future__ import annotations

import argparse
import json
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=("echo", "ping"), required=True)
    parser.add_argument("--rate-hz", type=float, default=1000.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--output", default="")
    args = parser.parse_args(argv)
    rclpy.init()
    from rclpy.experimental import EventsExecutor

    node = Node(f"bench_{args.role}")
    executor = EventsExecutor()
    executor.add_node(node)
    log = {"states": [], "commands": []}
    try:
        if args.role == "echo":
            publisher = node.create_publisher(Float64MultiArray, "bench_command", 10)
            reply = Float64MultiArray(data=[0.0] * 7)
            node.create_subscription(JointState, "bench_state", lambda m: publisher.publish(reply),
                                     qos_profile_sensor_data)
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.5)
        else:
            publisher = node.create_publisher(JointState, "bench_state", 10)
            node.create_subscription(Float64MultiArray, "bench_command",
                                     lambda m: log["commands"].append(time.perf_counter()), 10)
            state = JointState(name=[f"A{i}" for i in range(1, 8)], position=[0.0] * 7, velocity=[0.0] * 7,
                               effort=[0.0] * 7)
            while publisher.get_subscription_count() == 0:
                executor.spin_once(timeout_sec=0.05)
            executor.spin_once(timeout_sec=0.5)
            period = 1.0 / args.rate_hz
            start = time.perf_counter()
            next_due = start
            while time.perf_counter() - start < args.seconds:
                now = time.perf_counter()
                if now >= next_due:
                    next_due += period
                    publisher.publish(state)
                    log["states"].append(time.perf_counter())
                executor.spin_once(timeout_sec=max(0.0, min(next_due - time.perf_counter(), 0.001)))
            with open(args.output, "w") as handle:
                json.dump(log, handle)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
