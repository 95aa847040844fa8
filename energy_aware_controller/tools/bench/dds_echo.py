"""The DDS floor for the closed-loop benchmark: a bare rclpy JointState → Float64MultiArray echo.

``--role echo`` answers every ``bench_state`` with a 7-value ``bench_command``;
``--role ping`` publishes states at ``--rate-hz`` for ``--seconds`` and writes the
same latency log as the sim node (wall times of states sent and answers received).
Both use the EventsExecutor and the QoS of the nodes (states: reliable publisher,
sensor-data subscriber; commands: reliable keep-last-1 publisher, best-effort
keep-last-1 subscriber). With ``--raw`` both sides take and publish CDR bytes, as the
sim and controller nodes do (ros_wire/per_tick_messages.py); without it they go
through rclpy's Python messages.
"""
from __future__ import annotations

import argparse
import json
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
COMMAND_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)
COMMAND_SUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=("echo", "ping"), required=True)
    parser.add_argument("--rate-hz", type=float, default=1000.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--output", default="")
    parser.add_argument("--raw", action="store_true", help="take and publish CDR bytes, as the nodes do")
    args = parser.parse_args(argv)
    rclpy.init()
    from rclpy.experimental import EventsExecutor

    from ...ros_wire.per_tick_messages import Float64ArrayWriter, JointStateWriter

    node = Node(f"bench_{args.role}")
    executor = EventsExecutor()
    executor.add_node(node)
    log = {"states": [], "commands": []}
    names = [f"A{i}" for i in range(1, 8)]
    zeros = [0.0] * 7
    try:
        if args.role == "echo":
            publisher = node.create_publisher(Float64MultiArray, "bench_command", COMMAND_PUB_QOS)
            reply = Float64ArrayWriter(7).serialize(zeros) if args.raw else Float64MultiArray(data=zeros)
            node.create_subscription(JointState, "bench_state", lambda m: publisher.publish(reply),
                                     qos_profile_sensor_data, raw=args.raw)
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.5)
        else:
            publisher = node.create_publisher(JointState, "bench_state", STATE_QOS)
            node.create_subscription(Float64MultiArray, "bench_command",
                                     lambda m: log["commands"].append(time.perf_counter()), COMMAND_SUB_QOS,
                                     raw=args.raw)
            if args.raw:
                writer = JointStateWriter(names)

                def state(sequence: int) -> bytes:
                    return writer.serialize(sequence // 1000, (sequence % 1000) * 1_000_000, zeros, zeros, zeros)
            else:
                message = JointState(name=names, position=zeros, velocity=zeros, effort=zeros)

                def state(sequence: int) -> JointState:
                    message.header.stamp.sec, message.header.stamp.nanosec = sequence // 1000, \
                        (sequence % 1000) * 1_000_000
                    return message
            while publisher.get_subscription_count() == 0:
                executor.spin_once(timeout_sec=0.05)
            executor.spin_once(timeout_sec=0.5)
            period = 1.0 / args.rate_hz
            start = time.perf_counter()
            next_due = start
            sequence = 0
            while time.perf_counter() - start < args.seconds:
                now = time.perf_counter()
                if now >= next_due:
                    next_due += period
                    sequence += 1
                    publisher.publish(state(sequence))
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
