"""The trajectory node as a process: goal_pose stream, interpolation, sim time, bad files."""
from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from ros_probe import ros_init
from energy_aware_controller.processes import running_node

pytestmark = pytest.mark.ros

RATE_HZ = 50.0


@pytest.fixture(scope="module")
def ros_node():
    ros_init()
    node = rclpy.create_node("trajectory_test_listener")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture
def ramp_file(tmp_path):
    """x goes from 0 to 10 m in 10 s (so x = t), with a quarter turn about z."""
    path = tmp_path / "ramp.yaml"
    path.write_text(yaml.safe_dump({"waypoints": [
        {"time": 0.0, "position": [0.0, 1.0, 2.0], "orientation": [0, 0, 0, 1]},
        {"time": 10.0, "position": [10.0, 1.0, 2.0], "orientation": [0, 0, 0.7071068, 0.7071068]},
    ]}))
    return path


def stamp_s(msg: PoseStamped) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class GoalListener:
    def __init__(self, node):
        self.node = node
        self.messages: list[PoseStamped] = []
        self.subscription = node.create_subscription(
            PoseStamped, "goal_pose", self.messages.append, 100)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)

    def spin_for(self, seconds: float, until=lambda: False) -> None:
        deadline = time.monotonic() + seconds
        while not until():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            self.executor.spin_once(timeout_sec=min(0.02, remaining))

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_subscription(self.subscription)


def check_ramp(messages: list[PoseStamped]) -> None:
    first = messages[0]
    for msg in messages:
        assert msg.header.frame_id == "link_0"
        elapsed = stamp_s(msg) - stamp_s(first)
        # x follows the node clock: x(t) = t, started at the first message
        assert msg.pose.position.x - first.pose.position.x == pytest.approx(elapsed, abs=1e-6)
        assert (msg.pose.position.y, msg.pose.position.z) == pytest.approx((1.0, 2.0))
        norm = sum(v * v for v in (msg.pose.orientation.x, msg.pose.orientation.y,
                                   msg.pose.orientation.z, msg.pose.orientation.w))
        assert norm == pytest.approx(1.0)
        assert msg.pose.orientation.x == msg.pose.orientation.y == 0.0


def test_goals_stream_at_the_rate_with_interpolated_values(ros_node, ramp_file):
    listener = GoalListener(ros_node)
    # an integer rate is accepted for the float parameter
    args = ["--ros-args", "-p", f"trajectory_file:={ramp_file}", "-p", f"rate_hz:={int(RATE_HZ)}"]
    with running_node("trajectory", args) as node:
        listener.spin_for(15.0, until=lambda: len(listener.messages) > 0)
        assert listener.messages, node.output()
        listener.messages.clear()
        # a second's worth of goals arrives (bounded wait, whatever the machine's load)
        listener.spin_for(20.0, until=lambda: len(listener.messages) >= RATE_HZ)
        assert len(listener.messages) >= RATE_HZ, node.output()
    listener.close()
    received = listener.messages
    # never faster than the rate: consecutive goals are stamped at least ~a period apart
    gaps = np.diff([stamp_s(m) for m in received])
    assert np.all(gaps >= 0.5 / RATE_HZ), gaps.min()
    check_ramp(received)
    assert received[0].pose.position.x < 10.0  # still on the ramp, not held
    mid = received[len(received) // 2]
    # slerp about z: the angle grows as x, 90 deg at x = 10 (z = sin(angle / 2))
    assert mid.pose.orientation.z == pytest.approx(
        math.sin(0.25 * math.pi * mid.pose.position.x / 10.0), abs=1e-6)


def test_follows_simulation_time_not_the_wall_clock(ros_node, ramp_file):
    listener = GoalListener(ros_node)
    clock_pub = ros_node.create_publisher(Clock, "/clock", QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE))
    args = ["--ros-args", "-p", f"trajectory_file:={ramp_file}", "-p", f"rate_hz:={RATE_HZ}",
            "-p", "use_sim_time:=true"]
    sim_ns = 1_000_000_000

    def tick(step_ns: int) -> None:
        nonlocal sim_ns
        sim_ns += step_ns
        clock_pub.publish(Clock(clock=rclpy.time.Time(nanoseconds=sim_ns).to_msg()))

    with running_node("trajectory", args) as node:
        deadline = time.monotonic() + 15.0
        while not listener.messages and time.monotonic() < deadline:
            tick(5_000_000)
            listener.spin_for(0.01)
        assert listener.messages, node.output()
        first_sim_s = sim_ns * 1e-9
        # 3 s of simulation time, 5 ms per step, as fast as the loop goes (~5x real time)
        for _ in range(600):
            tick(5_000_000)
            listener.spin_for(0.001)
        last_sim_s = sim_ns * 1e-9
        listener.spin_for(20.0, until=lambda: listener.messages
                          and stamp_s(listener.messages[-1]) >= last_sim_s - 2.0 / RATE_HZ)
        # sim time stands still: a node paced by sim time publishes at most what it still owed
        # (a wall-paced one would send RATE_HZ / 2 more), none stamped past the last /clock
        count = len(listener.messages)
        listener.spin_for(0.5)
        late = listener.messages[count:]
        assert len(late) <= 5, f"{len(late)} goals came while the sim clock stood still"
        assert all(stamp_s(m) <= last_sim_s + 1e-9 for m in late)
    listener.close()
    ros_node.destroy_publisher(clock_pub)
    received = [m for m in listener.messages if stamp_s(m) >= first_sim_s]
    check_ramp(listener.messages)
    sim_span = sim_ns * 1e-9 - first_sim_s
    assert len(received) >= 0.5 * RATE_HZ * sim_span  # paced by sim time, not wall time
    assert stamp_s(listener.messages[-1]) == pytest.approx(sim_ns * 1e-9, abs=0.1)


def test_a_goal_for_time_zero_carries_a_stamp(ros_node, ramp_file):
    """Lockstep set-up: sim time 0, goals sent ahead from time zero. The controller reads
    a zero stamp as "apply on arrival", so the goal for t = 0 must not carry one."""
    listener = GoalListener(ros_node)
    clock_pub = ros_node.create_publisher(Clock, "/clock", QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE))
    args = ["--ros-args", "-p", f"trajectory_file:={ramp_file}", "-p", f"rate_hz:={RATE_HZ}",
            "-p", "use_sim_time:=true", "-p", "start_time_s:=0.0", "-p", "lead_s:=0.5"]
    expected = int(0.5 * RATE_HZ) + 1  # the goals for 0, 0.02, ..., 0.5 s
    with running_node("trajectory", args) as node:
        deadline = time.monotonic() + 20.0
        while len(listener.messages) < expected and time.monotonic() < deadline:
            clock_pub.publish(Clock())  # sim time stays at 0, as a paused lockstep sim's
            listener.spin_for(0.05)
        assert len(listener.messages) >= expected, (len(listener.messages), node.output())
    listener.close()
    ros_node.destroy_publisher(clock_pub)
    stamps_ns = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in listener.messages]
    assert stamps_ns[0] == 1  # the goal for time zero, stamped as close to it as a stamp can be
    assert stamps_ns[1:expected] == [round(k * 1e9 / RATE_HZ) for k in range(1, expected)]
    assert listener.messages[0].pose.position.x == pytest.approx(0.0, abs=1e-9)  # its pose: t = 0's


@pytest.mark.parametrize("content, expected", [
    ({"waypoints": [{"time": 1.0, "position": [0, 0, 0], "orientation": [0, 0, 0, 1]},
                    {"time": 1.0, "position": [1, 0, 0], "orientation": [0, 0, 0, 1]}]},
     "not after"),
    ({"waypoints": [{"time": 0.0, "position": [0, 0, 0], "orientation": [0, 0, 0, 2]}]},
     "not a unit quaternion"),
])
def test_bad_trajectory_file_is_refused_with_a_clear_error(tmp_path, content, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(content))
    with running_node("trajectory", ["--ros-args", "-p", f"trajectory_file:={path}"]) as node:
        code = node.popen.wait(timeout=20)
        log = node.output()
    assert code == 1, log
    assert str(path) in log and expected in log and "Traceback" not in log, log


def test_unknown_named_trajectory_lists_the_available_ones():
    with running_node("trajectory", ["--ros-args", "-p", "trajectory:=nope"]) as node:
        code = node.popen.wait(timeout=20)
        log = node.output()
    assert code == 1 and "multi_cartesian_constraints" in log and "Traceback" not in log, log


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_stops_cleanly_on_signal(ramp_file, sig):
    args = ["--ros-args", "-p", f"trajectory_file:={ramp_file}"]
    with running_node("trajectory", args) as node:
        assert node.wait_for_output("playing", 15.0), node.output()
        node.signal_group(getattr(signal, sig))
        code = node.popen.wait(timeout=10)
        log = node.output()
    assert code == 0 and "Traceback" not in log and "[FATAL]" not in log and "[ERROR]" not in log, log
