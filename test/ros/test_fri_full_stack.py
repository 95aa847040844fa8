"""The whole hardware path: controller ⇄ ROS ⇄ fri_bridge ⇄ UDP (127.0.0.1) ⇄ fri_robot.

Three node processes (the robot being the MuJoCo FRI emulator in TORQUE mode with
zero joint stiffness, i.e. the arm floats on the robot's own gravity compensation
plus what the bridge sends) and an in-test probe. Each case sends a goal 0.2 m
away, which must be reached, then a goal 0.2 m beyond wall C1 (x = 0.5), which
must not be crossed.

The robot emulator accepts a reply up to 20 send periods late before counting it as
missed, and judges the quality over 1000 messages: four Python processes share the
machine's cores with other work, and the real robot's strictness (reply before the next
message) would test the machine's scheduler rather than the protocol path
(scripts/bench_fri measures that); for the same reason the controller's joint_states
watchdog is 0.5 s instead of 50 ms. The wire, the session walk, the 1 and 2 ms send
periods and the packet loss (5 % of every datagram, both ways) are the real ones. The
emulator runs at normal priority (``realtime_priority:=0``): at SCHED_FIFO, with the
bridge's client process also real-time, both can preempt the controller and the bridge
node on a machine with few cores, and the extra delay of the torque loop through ROS
excites the light A1/A3 mode (below); the emulator's pacing at real-time priority is
measured by ``scripts/bench_fri --pacing``. Otherwise both FRI versions (2.7 framed), the
version given on the command line as a user types it (``fri_version:=2.7`` reaches the
nodes as a double). The robot sends from a fixed port and the bridge accepts datagrams
only from that address and port (``remote_host`` / ``remote_port``), as KUKA's client
does with a configured controller address. The controller is given the send period as
``loop_period_s``, as docs/real_robot.md says: with the 1 ms default at a 2 ms send
period its stability caps would allow twice the gains, and under load the A1/A3 mode can
swing up to a safety stop.
"""
from __future__ import annotations

import socket

import numpy as np
import pytest
import rclpy
from rclpy.context import Context

from energy_aware_controller.processes import running_node
from helpers import IIWA_CONFIG
from ros_probe import Probe

pytestmark = pytest.mark.ros

CONFIG = str(IIWA_CONFIG)
START = "[0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0]"  # as test_closed_loop: clear of every wall


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def stack(request):
    period_ms, loss, version = request.param
    port = free_udp_port()
    robot_port = free_udp_port()
    # a private context: this module's and other modules' contexts never meet
    context = Context()
    rclpy.init(context=context)
    robot_args = ["--ros-args", "-p", f"client_port:={port}", "-p", f"send_period_ms:={period_ms}",
                  "-p", f"fri_version:={version}", "-p", f"bind_port:={robot_port}", "-p", "realtime_priority:=0",
                  "-p", f"loss_probability:={loss}", "-p", "seed:=7", "-p", "reply_deadline_cycles:=20",
                  "-p", "quality_window:=1000",
                  "-p", f"initial_positions_rad:={START}"]
    bridge_args = ["--ros-args", "-p", "bind_host:=127.0.0.1", "-p", f"port:={port}",
                   "-p", "gravity_check_period_s:=0.5", "-p", f"fri_version:={version}",
                   "-p", "remote_host:=127.0.0.1", "-p", f"remote_port:={robot_port}"]
    # the controller's stability caps assume the send period (docs/real_robot.md)
    controller_args = ["--ros-args", "--params-file", CONFIG, "-p", "watchdog_timeout_s:=0.5",
                       "-p", f"loop_period_s:={period_ms / 1000}"]
    try:
        yield from _stack(period_ms, context, robot_args, bridge_args, controller_args)
    finally:
        context.try_shutdown()


def _stack(period_ms, context, robot_args, bridge_args, controller_args):
    with running_node("fri_robot", robot_args) as robot, \
            running_node("fri_bridge", bridge_args) as bridge, \
            running_node("controller", controller_args) as controller:
        probe = Probe(f"fri_probe_{period_ms}", context=context)
        fri = {}

        def on_diagnostics(msg):
            for status in msg.status:
                if status.name.startswith(("fri_bridge", "fri_robot")):
                    fri[status.name.split(":")[0]] = {kv.key: kv.value for kv in status.values}

        from diagnostic_msgs.msg import DiagnosticArray
        probe.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
        ready = probe.spin_until(
            lambda: len(probe.poses) > 200
            and fri.get("fri_robot", {}).get("session_state") == "COMMANDING_ACTIVE"
            and fri.get("fri_bridge", {}).get("torque_enabled") == "True",
            120.0)  # the controller may first compile its kernels (after an edit of control/ or model/)
        logs = lambda: "\n".join(p.output()[-3000:] for p in (robot, bridge, controller))  # noqa: E731
        assert ready, f"{fri}\n{logs()}"
        try:
            yield probe, fri, logs, (robot, bridge, controller)
        finally:
            probe.close()


# The light mode these cases watch: with A2 near 0 the axes of A1, A3 and A5 line up, and
# turning A1 and A3 against each other barely moves the flange. Only the controller's joint
# damping holds that mode, and delayed damping pumps energy into it, until a joint exceeds
# twice its data-sheet velocity and the emulator's safety check stops the session
# ("commanded position of A3 jumped ..."). Delay on the FRI side is what excites it: late
# or skipped replies and stale commands, or an emulator catching up after a stall with a
# burst of cycles on one old torque. Hence the bridge answers from a process of its own (no
# wait for the GIL behind the ROS executor) and the emulator's simulated time falls behind
# instead of bursting.
@pytest.mark.parametrize("stack", [
    pytest.param((1, 0.0, "1.15"), id="1ms"),
    pytest.param((1, 0.05, "1.15"), id="1ms-5%loss"),
    pytest.param((2, 0.0, "1.15"), id="2ms"),
    pytest.param((2, 0.05, "1.15"), id="2ms-5%loss"),
    pytest.param((1, 0.0, "2.7"), id="1ms-2.7"),
    pytest.param((2, 0.05, "2.7"), id="2ms-5%loss-2.7"),
], indirect=True)
def test_goal_reached_and_walls_kept_over_fri(stack, request):
    probe, fri, logs, processes = stack
    version = request.node.callspec.params["stack"][2]
    aborts_at_start = int(fri["fri_robot"]["overlay_aborts"])
    _, start, orientation = probe.poses[-1]
    goal = start + np.array([0.0, 0.2, 0.0])
    probe.send_goal(goal, orientation)
    assert probe.spin_until(lambda: np.linalg.norm(probe.poses[-1][1] - goal) < 0.005, 12.0), \
        f"flange {probe.poses[-1][1]} vs goal {goal}\n{fri}\n{logs()}"
    assert probe.stored_energy().max() <= 2.0 * 1.01

    wall_goal = np.array([0.7, goal[1], start[2]])  # 0.2 m beyond C1 (x = 0.5)
    first = len(probe.constraints)
    probe.send_goal(wall_goal, orientation)
    columns = [i for i, label in enumerate(probe.constraint_labels) if label.startswith("distance:")]
    # the energy and power budgets make the approach slow; the wall field takes over within 0.05 m
    near = probe.spin_until(lambda: probe.constraints[-1][columns].min() < 0.05, 15.0)
    probe.spin_for(1.0)  # and it stays out
    distances = np.array([c[columns] for c in probe.constraints[first:]])
    assert distances.min() > 0.0, f"a point crossed a wall: {distances.min():.4f} m"
    assert near, f"closest point {distances.min():.3f} m from a wall\n{fri}\n{logs()}"
    assert max(p[1][0] for p in probe.poses) < 0.5

    robot = fri["fri_robot"]
    assert robot["session_state"] == "COMMANDING_ACTIVE", f"{fri}\n{logs()}"
    assert robot["safety_state"] == "NORMAL_OPERATION"
    assert int(robot["overlay_aborts"]) == aborts_at_start, f"{fri}\n{logs()}"
    assert int(fri["fri_bridge"]["bad_datagrams"]) == 0
    assert int(fri["fri_bridge"]["foreign_datagrams"]) == 0  # every datagram came from the robot's port
    assert fri["fri_bridge"]["fri_version"] == version
    assert int(robot["bad_commands"]) == 0 and int(robot["unknown_reflected"]) == 0
    assert int(robot["client_counter_stalls"]) == 0
    assert all(p.alive() for p in processes)
