"""The ``fri_robot`` and ``fri_bridge`` executables as a user starts and stops them.

* ``-p fri_version:=1.15`` exactly as ``docs/real_robot.md`` shows it (the ROS
  command line makes it a double) starts both nodes, which then speak that version
  to each other; an unsupported version is one FATAL line naming it, exit code 1;
* SIGINT and SIGTERM stop both nodes with exit code 0 and nothing at FATAL or ERROR;
* the bridge's stale-command handling trips at the first check after
  ``command_timeout_s`` on the clock its loop uses (the ages it reports in
  /diagnostics), with the emulator in a process of its own at the default port
  layout (robot on a fixed port, the bridge filtering on it).
"""
from __future__ import annotations

import signal
import socket
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from energy_aware_controller.processes import running_node
from helpers import pid_alive, wait_until

pytestmark = pytest.mark.ros


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _args(version_text: str, robot_port: int, client_port: int):
    robot = ["--ros-args", "-p", f"fri_version:={version_text}", "-p", f"bind_port:={robot_port}",
             "-p", f"client_port:={client_port}", "-p", "send_period_ms:=2", "-p", "reply_deadline_cycles:=10",
             "-p", "diagnostics_period_s:=0.05"]
    bridge = ["--ros-args", "-p", f"fri_version:={version_text}", "-p", "bind_host:=127.0.0.1",
              "-p", f"port:={client_port}", "-p", "remote_host:=127.0.0.1", "-p", f"remote_port:={robot_port}",
              "-p", "gravity_check:=false"]
    return robot, bridge


class Watcher(Node):
    """Keeps the newest /diagnostics of both FRI nodes; can publish effort_commands."""

    def __init__(self, context):
        super().__init__("fri_nodes_watcher", context=context)
        self.fri: dict[str, dict] = {}
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.effort = self.create_publisher(Float64MultiArray, "effort_commands",
                                            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith(("fri_bridge", "fri_robot")):
                self.fri[status.name.split(":")[0]] = {kv.key: kv.value for kv in status.values}


@pytest.fixture
def watcher():
    context = Context()
    rclpy.init(context=context)
    node = Watcher(context)
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def spin_until(condition, timeout_s, each=None):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
            if each is not None:
                each()
            if condition():
                return True
        return bool(condition())

    node.spin_until = spin_until
    try:
        yield node
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def _bad_lines(output: str) -> list[str]:
    return [line for line in output.splitlines() if "[FATAL]" in line or "[ERROR]" in line or "Traceback" in line]


@pytest.mark.parametrize("version_text, version", [("1.15", "1.15"), ("2.7", "2.7"), ("'2.7'", "2.7")])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_the_nodes_start_as_typed_talk_and_stop_cleanly(watcher, version_text, version, sig):
    robot_port, client_port = free_udp_port(), free_udp_port()
    robot_args, bridge_args = _args(version_text, robot_port, client_port)
    with running_node("fri_robot", robot_args) as robot, running_node("fri_bridge", bridge_args) as bridge:
        assert watcher.spin_until(
            lambda: watcher.fri.get("fri_robot", {}).get("session_state") == "COMMANDING_ACTIVE"
            and watcher.fri.get("fri_bridge", {}).get("session_state") == "COMMANDING_ACTIVE", 60.0), \
            f"{watcher.fri}\n{robot.output()}\n{bridge.output()}"
        assert watcher.fri["fri_bridge"]["fri_version"] == version
        assert f"FRI {version} robot emulator on UDP 127.0.0.1:{robot_port}" in robot.output()
        assert int(watcher.fri["fri_bridge"]["foreign_datagrams"]) == 0
        assert int(watcher.fri["fri_robot"]["bad_commands"]) == 0
        pid = int(watcher.fri["fri_robot"]["emulator_pid"])
        assert pid != robot.pid
        for process in (robot, bridge):
            process.popen.send_signal(sig)  # the node itself, as a terminal's Ctrl-C or a supervisor would
        for process in (robot, bridge):
            assert process.popen.wait(timeout=15) == 0, process.output()
        for process in (robot, bridge):
            assert not _bad_lines(process.output()), process.output()
        wait_until(lambda: not pid_alive(pid), 10.0, f"emulator process {pid} to end with fri_robot")


@pytest.mark.parametrize("name", ["fri_robot", "fri_bridge"])
def test_an_unsupported_version_is_one_fatal_line(name):
    with running_node(name, ["--ros-args", "-p", "fri_version:=2.5", "-p", "port:=0", "-p", "bind_port:=0"]) \
            as node:
        assert node.popen.wait(timeout=60) == 1, node.output()
        output = node.output()
        assert "cannot start" in output and "'2.5'" in output and "Traceback" not in output, output


def test_a_command_mode_the_emulator_does_not_emulate_is_refused_at_start():
    with running_node("fri_robot", ["--ros-args", "-p", "fri_version:=2.7", "-p", "bind_port:=0",
                                    "-p", "client_command_mode:=CARTESIAN_POSE"]) as node:
        assert node.popen.wait(timeout=60) == 1, node.output()
        assert "CARTESIAN_POSE" in node.output() and "not emulated" in node.output(), node.output()


def test_the_bridge_trips_its_command_timeout_at_the_first_check_after_it(watcher):
    timeout_s = 0.05
    robot_port, client_port = free_udp_port(), free_udp_port()
    robot_args, bridge_args = _args("1.15", robot_port, client_port)
    bridge_args += ["-p", f"command_timeout_s:={timeout_s}"]
    with running_node("fri_robot", robot_args) as robot, running_node("fri_bridge", bridge_args) as bridge:
        publish = lambda: watcher.effort.publish(Float64MultiArray(data=[0.0] * 7))  # noqa: E731
        assert watcher.spin_until(lambda: watcher.fri.get("fri_bridge", {}).get("command_fresh") == "True", 60.0,
                                  each=publish), f"{watcher.fri}\n{robot.output()}\n{bridge.output()}"
        assert watcher.spin_until(lambda: int(watcher.fri["fri_bridge"]["command_timeouts"]) >= 1, 10.0), \
            watcher.fri
        diagnostics = watcher.fri["fri_bridge"]
        trip_s, last_fresh_s = float(diagnostics["timeout_trip_age_s"]), float(diagnostics["timeout_last_fresh_age_s"])
        # measured by the loop on its own clock: still fresh at the check before, stale at this one
        assert last_fresh_s <= timeout_s < trip_s, diagnostics
        # the checks come with the monitoring messages (2 ms here): the stated bound is one
        # message interval, with room for the reply loop being descheduled on a busy machine
        assert trip_s - last_fresh_s <= 0.1, diagnostics
        assert np.isfinite(trip_s)
