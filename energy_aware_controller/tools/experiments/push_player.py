"""The experiment runner's own rclpy node (:mod:`.runner`): it follows ``/clock``, plays
the experiment's "human" pushes (``external_wrench``, ``external_joint_torques``)
stamped ahead of their sim time, publishes ``/experiment``, and watches the graph, the
nodes' ``/diagnostics`` and the first goal for the runner."""
from __future__ import annotations

import json
import time

from .scenario import Experiment

PUSH_PERIOD_S = 0.01          # sim time between push samples
LEAD_S = 0.5                  # pushes (and the runner's goals) go out this much sim time ahead of their stamps
QUEUE_STALL_S = 30.0
"""Lockstep: how long the sim's and the controller's queues of inputs sent ahead may stop growing."""


class PushPlayer:
    """The runner's rclpy node: follows /clock, publishes the experiment's pushes.

    Every push sample of the grid t0 + k · PUSH_PERIOD_S is sent once, LEAD_S of sim time
    ahead, stamped with its time (``external_wrench``: header.stamp;
    ``external_joint_torques``: the ``stamp:`` layout label): the sim applies each at the
    step that reaches its stamp, whenever the message arrives."""

    def __init__(self, experiment: Experiment):
        import rclpy
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

        self._rclpy = rclpy
        self._wrench_type, self._array_type, self._string_type = WrenchStamped, Float64MultiArray, String
        self._dimension_type = MultiArrayDimension
        self.experiment = experiment
        self.node = rclpy.create_node("experiment_runner")
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # keep all: a sample a slow reader has not acknowledged yet is never overwritten
        ahead = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        self.info_pub = self.node.create_publisher(String, "/experiment", latched)
        self.wrench_pub = self.node.create_publisher(WrenchStamped, "external_wrench", ahead)
        self.torque_pub = self.node.create_publisher(Float64MultiArray, "external_joint_torques", ahead)
        self.node.create_subscription(Clock, "/clock", self._on_clock, 10)
        from diagnostic_msgs.msg import DiagnosticArray
        self.diagnostics: dict[str, dict[str, str]] = {}  # the latest values of each status, by name prefix
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        from geometry_msgs.msg import PoseStamped
        self.first_goal_stamp_s: float | None = None  # the trajectory's time zero (real time)
        self.node.create_subscription(PoseStamped, "goal_pose", self._on_goal,
                                      QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        self.sim_time_s: float | None = None
        self.t0: float | None = None
        self._next_push_index = 0
        self._done = False
        from rclpy.experimental import EventsExecutor
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)

    def _on_goal(self, msg) -> None:
        if self.first_goal_stamp_s is None:
            self.first_goal_stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0.001)))

    def spin_until_done(self, future, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not future.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return future.done()

    def publish_info(self, info: dict) -> None:
        self.info_pub.publish(self._string_type(data=json.dumps(info)))

    def subscribed(self, topic: str, node_name: str) -> bool:
        return any(info.node_name == node_name for info in self.node.get_subscriptions_info_by_topic(topic))

    def pushes_matched(self) -> bool:
        """Every subscriber of the push topics the graph shows (the sim among them) has
        matched this node's writers: a sample published before its reader matched reaches
        nobody (volatile), so the pushes sent ahead wait for this."""
        publishers = [(self.wrench_pub, "external_wrench")]
        if self.experiment.joint_pushes:
            publishers.append((self.torque_pub, "external_joint_torques"))
        for publisher, topic in publishers:
            readers = self.node.get_subscriptions_info_by_topic(self.node.resolve_topic_name(topic))
            if not any(info.node_name == "sim" for info in readers) \
                    or publisher.get_subscription_count() < len(readers):
                return False
        return True

    def publishes(self, topic: str, node_name: str) -> bool:
        return any(info.node_name == node_name for info in self.node.get_publishers_info_by_topic(topic))

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            self.diagnostics[status.name.split(":")[0]] = {kv.key: kv.value for kv in status.values}

    def diagnostic_value(self, node: str, key: str) -> str | None:
        return self.diagnostics.get(node, {}).get(key)

    def publish_all_pushes(self) -> int:
        """Every push sample of the experiment at once, each stamped (lockstep, before the sim
        runs: then none can be late); returns how many messages went out."""
        from rclpy.duration import Duration

        count = 0
        end = self.experiment.pushes_end_s + 2 * PUSH_PERIOD_S
        k = 0
        while True:
            t = k * PUSH_PERIOD_S
            count += self._publish_pushes(t, self.t0 + t)
            k += 1
            if k % 200 == 0:  # let the readers take them: a loaded machine's sim takes them slowly
                for publisher in (self.wrench_pub, self.torque_pub):
                    waited_s = 0.0
                    while not publisher.wait_for_all_acked(Duration(seconds=1.0)):
                        waited_s += 1.0
                        if waited_s >= QUEUE_STALL_S:
                            raise RuntimeError(f"the push readers took none of the pushes sent ahead in "
                                               f"{QUEUE_STALL_S:.0f} s")
            if t >= end:
                break
        self._done = True
        return count

    def _on_clock(self, msg) -> None:
        now = msg.clock.sec + msg.clock.nanosec * 1e-9
        self.sim_time_s = now
        if self.t0 is None or self._done:
            return
        end = self.experiment.pushes_end_s + 2 * PUSH_PERIOD_S
        while True:
            t = self._next_push_index * PUSH_PERIOD_S
            stamp_s = self.t0 + t
            if stamp_s > now + LEAD_S:
                return
            self._publish_pushes(t, stamp_s)
            self._next_push_index += 1
            if t >= end:  # the last sample, all zero, clears every push
                self._done = True
                return

    def _publish_pushes(self, t: float, stamp_s: float) -> int:
        from builtin_interfaces.msg import Time as TimeMsg

        count = 0
        sec, nanosec = divmod(int(round(stamp_s * 1e9)), 1_000_000_000)
        for link, force in self.experiment.external_wrenches(t).items():
            wrench = self._wrench_type()
            wrench.header.stamp = TimeMsg(sec=sec, nanosec=nanosec)
            wrench.header.frame_id = link
            wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z = (float(v) for v in force)
            self.wrench_pub.publish(wrench)
            count += 1
        if self.experiment.joint_pushes:
            torques = self._array_type(data=[float(v) for v in self.experiment.external_joint_torques(t)])
            torques.layout.dim = [self._dimension_type(label=f"stamp:{sec:010d}.{nanosec:09d}",
                                                       size=len(torques.data), stride=len(torques.data))]
            self.torque_pub.publish(torques)
            count += 1
        return count

    def set_parameter(self, node_name: str, name: str, value, timeout_s: float = 30.0) -> None:
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.node, node_name)
        if not client.wait_for_services(timeout_sec=timeout_s):
            raise RuntimeError(f"{node_name}'s parameter services did not come up in {timeout_s:.0f} s")
        future = client.set_parameters([Parameter(name, value=value)])
        if not self.spin_until_done(future, timeout_s) or not future.result().results[0].successful:
            raise RuntimeError(f"could not set {node_name} {name} := {value!r}: "
                               f"{future.result().results[0].reason if future.done() else 'no answer'}")

    def destroy(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()
