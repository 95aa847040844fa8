"""Trajectory node: plays a desired-pose trajectory as a stream of ``goal_pose`` messages.

This is also the example of how a node of your own feeds goals to the controller: publish
``geometry_msgs/PoseStamped`` on ``goal_pose``, ``header.frame_id`` the robot's base frame,
at a steady rate on the node clock: from a timer in real time; with ``use_sim_time``
from the ``/clock`` messages themselves (every sample of the grid up to the clock's
time, each stamped with its own time), so that a lockstep simulator running faster than
real time gets every goal, not only those a sim-time timer happens to be serviced for.
With ``lead_s`` each goal goes out that long before its time, stamped with its time: the
controller applies a goal at the tick that reaches its stamp, so a run is reproducible
whenever the messages arrive. The trajectory logic itself (YAML loading,
interpolation) is ROS-free, in ``energy_aware_controller/trajectory``.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.nodes.node_support import run_node
from energy_aware_controller.config.node_parameters.trajectory import TRAJECTORY_PARAMETERS
from energy_aware_controller.nodes.parameters import declare_specs
from energy_aware_controller.trajectory import (PoseTrajectory, load_trajectory,
                                                named_trajectory_path)

ZERO_TIME_STAMP_NS = 1  # the stamp of a goal for time zero (see publish_goal)


class TrajectoryNode(Node):
    """Publishes ``goal_pose`` sampled from the trajectory, time zero at the first tick."""

    def __init__(self):
        super().__init__("trajectory")
        p = declare_specs(self, TRAJECTORY_PARAMETERS)
        if not p["rate_hz"] > 0.0:
            raise ConfigError(f"rate_hz must be > 0, got {p['rate_hz']}")
        path = p["trajectory_file"] or named_trajectory_path(p["trajectory"])
        self.trajectory: PoseTrajectory = load_trajectory(path)
        self.frame_id = p["frame_id"]
        self.loop = p["loop"]
        if not p["lead_s"] >= 0.0:
            raise ConfigError(f"lead_s must be >= 0, got {p['lead_s']}")
        self.lead_ns = int(round(p["lead_s"] * 1e9))
        self.start_ns: int | None = int(round(p["start_time_s"] * 1e9)) if p["start_time_s"] >= 0.0 else None
        self.holding = False
        # reliable, keep last 10000: goals sent ahead are not dropped on the way
        self.publisher = self.create_publisher(PoseStamped, "goal_pose", QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE))
        self.wait_for_subscribers = int(p["wait_for_subscribers"])
        self.period_ns = int(round(1e9 / p["rate_hz"]))
        self.next_goal_ns: int | None = None  # the time (stamp) of the next goal of the grid
        if self.get_parameter("use_sim_time").value:
            self.create_subscription(Clock, "/clock", lambda message: self.publish_due(
                Time.from_msg(message.clock).nanoseconds, from_clock=True), 10)
        else:
            self.create_timer(1.0 / p["rate_hz"], lambda: self.publish_due(self.get_clock().now().nanoseconds))
        self.get_logger().info(
            f"playing {str(path)!r} ({self.trajectory.duration_s:g} s, "
            f"{len(self.trajectory.waypoints)} waypoints) on goal_pose at {p['rate_hz']:g} Hz"
            + (", looping" if self.loop else "") + (f", {p['lead_s']:g} s ahead" if self.lead_ns else ""))

    def publish_due(self, now_ns: int, from_clock: bool = False) -> None:
        """Every goal of the grid start + k / rate whose time is at most ``lead_s`` ahead of
        now, each stamped with its own time: a missed /clock message (a busy node, a sim
        running faster than real time) still sends its goals, and goals go out ahead."""
        if now_ns == 0 and not from_clock:
            return  # simulation time, no /clock received yet (a /clock at 0 is a time)
        if self.next_goal_ns is None:
            if self.publisher.get_subscription_count() < self.wait_for_subscribers:
                return
            if self.start_ns is None:
                self.start_ns = now_ns
            self.next_goal_ns = self.start_ns
        while self.next_goal_ns <= now_ns + self.lead_ns:
            self.publish_goal(self.next_goal_ns)
            self.next_goal_ns += self.period_ns

    def publish_goal(self, goal_ns: int) -> None:
        t_s = max(goal_ns - self.start_ns, 0) * 1e-9
        position, orientation = self.trajectory.sample(t_s, loop=self.loop)
        msg = PoseStamped()
        # a zero stamp means "no stamp, apply on arrival" to the controller (ROS's
        # convention), so the goal for time zero would act at whatever tick it happens to
        # arrive at; stamped 1 ns it acts at the first tick after time zero, every run
        msg.header.stamp = Time(nanoseconds=max(goal_ns, ZERO_TIME_STAMP_NS)).to_msg()
        msg.header.frame_id = self.frame_id
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
        (msg.pose.orientation.x, msg.pose.orientation.y,
         msg.pose.orientation.z, msg.pose.orientation.w) = map(float, orientation)
        self.publisher.publish(msg)
        if not self.loop and not self.holding and t_s >= self.trajectory.duration_s:
            self.holding = True
            self.get_logger().info("trajectory finished; holding its last waypoint")


def main(args=None) -> int:
    """SIGINT/SIGTERM end the spin between callbacks (node_support.run_node): raised inside
    the /clock callback that publishes goals, they were logged as a FATAL callback failure."""
    return run_node(TrajectoryNode, "trajectory", args)


if __name__ == "__main__":
    sys.exit(main())
