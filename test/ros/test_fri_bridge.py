"""The real ``fri_bridge`` node process ⇄ UDP (127.0.0.1) ⇄ the FRI robot emulator in this process.

This test process also plays the controller: an rclpy node with a
``compensate_gravity`` parameter (the bridge reads it through the parameter
service) that publishes ``effort_commands``.
"""
import os
import signal
import socket
import sys
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from energy_aware_controller.model.robot_model import RobotModel
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.fri.gravity import gravity_function
from energy_aware_controller.fri.emulator.config import EmulatorConfig
from energy_aware_controller.fri.emulator.robot import FriRobotEmulator
from helpers import pid_alive, wait_until
from ros_probe import ros_init
from energy_aware_controller.processes import running_node

pytestmark = pytest.mark.ros

ROBOT = RobotModel.from_urdf(iiwa7_urdf_path())
GRAVITY_NM = gravity_function(ROBOT)
NAMES = ["j1", "j2", "j3", "j4", "j5", "j6", "j7"]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class FakeController(Node):
    """Declares compensate_gravity; records joint_states and the bridge's diagnostics."""

    def __init__(self, name: str, compensate_gravity: bool):
        super().__init__(name)
        self.declare_parameter("compensate_gravity", compensate_gravity)
        self.states: list[JointState] = []
        self.diagnostics: dict[str, dict] = {}
        self.levels: dict[str, int] = {}
        self.publisher = self.create_publisher(
            Float64MultiArray, "effort_commands", QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.create_subscription(JointState, "joint_states", self.states.append, 10)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith("fri_bridge"):
                self.diagnostics = {kv.key: kv.value for kv in status.values}
                self.levels["bridge"] = status.level[0] if isinstance(status.level, bytes) else status.level


@pytest.fixture(scope="module")
def ros():
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # the emulator thread shares this interpreter with the executor
    ros_init()
    yield
    rclpy.try_shutdown()
    sys.setswitchinterval(old)


class Stack:
    def __init__(self, controller: FakeController, emulator: FriRobotEmulator, bridge, port: int):
        self.controller, self.emulator, self.bridge, self.port = controller, emulator, bridge, port
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(controller)
        self.extra_nm = np.zeros(7)
        self.command = True

    def spin_until(self, condition, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)
            if self.command and self.controller.states:
                q = np.array(self.controller.states[-1].position)
                self.controller.publisher.publish(Float64MultiArray(data=(GRAVITY_NM(q) + self.extra_nm).tolist()))
            if condition():
                return True
        return False


@pytest.fixture
def stack_factory(ros):
    made = []

    def make(controller_name="fake_controller", compensate_gravity=True, bridge_args=()):
        port = free_udp_port()
        controller = FakeController(controller_name, compensate_gravity)
        emulator = FriRobotEmulator(EmulatorConfig(send_period_ms=2, client_port=port, reply_deadline_cycles=10,
                                                    bind_port=0))
        args = ["--ros-args", "-p", "bind_host:=127.0.0.1", "-p", f"port:={port}",
                "-p", f"controller_node:={controller_name}", "-p", "gravity_check_period_s:=0.5",
                "-p", f"joint_names:=[{','.join(repr(n) for n in NAMES)}]", *bridge_args]
        context = running_node("fri_bridge", args)
        bridge = context.__enter__()
        made.append((context, emulator, controller))
        assert bridge.wait_for_output("FRI 1.15 client on UDP", 20.0), bridge.output()
        emulator.start()
        return Stack(controller, emulator, bridge, port)

    yield make
    for context, emulator, controller in made:
        emulator.close()
        context.__exit__(None, None, None)
        controller.destroy_node()


def _active(stack):
    return stack.emulator.status.session_state == "COMMANDING_ACTIVE"


def test_joint_states_and_commands_flow_through_fri(stack_factory):
    stack = stack_factory()
    assert stack.spin_until(lambda: len(stack.controller.states) > 50, 20.0), stack.bridge.output()
    state = stack.controller.states[-1]
    assert list(state.name) == NAMES
    assert len(state.position) == 7 and len(state.velocity) == 7 and len(state.effort) == 7
    np.testing.assert_allclose(state.position, stack.emulator.joint_position_rad(), atol=0.05)

    assert stack.spin_until(lambda: _active(stack) and stack.controller.diagnostics.get("torque_enabled") == "True",
                            20.0), (stack.emulator.status, stack.controller.diagnostics, stack.bridge.output())
    stack.extra_nm = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5, -0.5])
    # the command is g(q) + extra; the bridge removes g(q): the robot receives extra
    assert stack.spin_until(lambda: np.allclose(stack.emulator.commanded_torque_nm(), stack.extra_nm, atol=0.05),
                            10.0), (stack.emulator.commanded_torque_nm(), stack.bridge.output())
    # (diagnostics come at 10 Hz; a load hiccup may have restarted the overlay meanwhile)
    assert stack.spin_until(lambda: stack.controller.diagnostics["session_state"] == "COMMANDING_ACTIVE", 10.0)
    diagnostics = stack.controller.diagnostics
    assert diagnostics["gravity_check"].startswith("ok")
    # the client process computes its turnaround percentiles once a second (nan before the first)
    assert stack.spin_until(lambda: float(stack.controller.diagnostics["turnaround_p50_us"]) > 0, 5.0), \
        stack.controller.diagnostics


def test_bad_datagrams_are_counted_and_the_node_survives(stack_factory):
    stack = stack_factory()
    assert stack.spin_until(lambda: len(stack.controller.states) > 20, 20.0), stack.bridge.output()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for payload in (b"", b"\xff" * 40, bytes.fromhex("0a 08 08 81 80 0d 10 01 18 07"), b"\x00" * 2000):
            sock.sendto(payload, ("127.0.0.1", stack.port))
    assert stack.spin_until(lambda: int(stack.controller.diagnostics.get("bad_datagrams", 0)) >= 3, 10.0), \
        (stack.controller.diagnostics, stack.bridge.output())
    count = len(stack.controller.states)
    assert stack.spin_until(lambda: len(stack.controller.states) > count + 50, 10.0)
    assert stack.bridge.alive()
    assert "bad datagram" in stack.bridge.output()
    assert stack.controller.diagnostics["internal_errors"] == "0"


def test_gravity_mismatch_refuses_torques(stack_factory):
    # remove_gravity defaults to true; a controller that leaves gravity out must be refused
    stack = stack_factory(controller_name="no_gravity_controller", compensate_gravity=False)
    stack.extra_nm = np.full(7, 1.0)
    assert stack.spin_until(lambda: _active(stack) and "not at all" in stack.controller.diagnostics.get(
        "gravity_check", ""), 20.0), (stack.controller.diagnostics, stack.bridge.output())
    stack.spin_until(lambda: False, 0.5)
    np.testing.assert_array_equal(stack.emulator.commanded_torque_nm(), np.zeros(7))
    assert stack.controller.diagnostics["torque_enabled"] == "False"
    assert stack.controller.levels["bridge"] == 2  # ERROR
    assert "gravity check" in stack.bridge.output()


def test_an_unanswered_gravity_read_is_asked_again(stack_factory):
    """A get_parameters read that gets no reply (here: the controller's executor does not
    run; under load a reply can be lost) is given up after 1 s and asked again; once
    the controller answers, torques are enabled."""
    stack = stack_factory(controller_name="stalled_controller")
    assert stack.bridge.wait_for_output("did not answer the compensate_gravity read", 15.0), stack.bridge.output()
    assert stack.spin_until(lambda: stack.controller.diagnostics.get("torque_enabled") == "True", 20.0), \
        (stack.controller.diagnostics, stack.bridge.output())
    assert "ok: /stalled_controller compensate_gravity=True" in stack.controller.diagnostics["gravity_check"]


def test_command_timeout_sends_zero_overlay(stack_factory):
    stack = stack_factory()
    stack.extra_nm = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    assert stack.spin_until(lambda: _active(stack) and stack.emulator.commanded_torque_nm()[6] > 0.2, 20.0), \
        (stack.controller.diagnostics, stack.bridge.output())
    stack.command = False
    assert stack.spin_until(lambda: int(stack.controller.diagnostics.get("command_timeouts", 0)) >= 1
                            and not np.any(stack.emulator.commanded_torque_nm()), 5.0), stack.controller.diagnostics
    assert stack.controller.diagnostics["command_fresh"] == "False"
    assert "zero overlay torque" in stack.bridge.output()


# --- the FRI client process lives and dies with the node ---

def _client_pid(stack) -> int:
    assert stack.spin_until(lambda: "client_process_pid" in stack.controller.diagnostics, 20.0), \
        stack.bridge.output()
    pid = int(stack.controller.diagnostics["client_process_pid"])
    assert pid != stack.bridge.pid and pid_alive(pid)
    return pid


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=lambda s: s.name)
def test_the_client_process_ends_with_the_node(stack_factory, sig):
    stack = stack_factory()
    child = _client_pid(stack)
    os.kill(stack.bridge.pid, sig)  # the node alone, not its process group
    wait_until(lambda: not pid_alive(child), 10.0,
               lambda: f"FRI client process {child} to end with the node ({sig.name})\n{stack.bridge.output()}")
    if sig != signal.SIGKILL:
        assert stack.bridge.popen.wait(timeout=10) == 0, stack.bridge.output()
        assert "ended unexpectedly" not in stack.bridge.output()


def test_a_client_process_that_dies_takes_the_node_down_loudly(stack_factory):
    stack = stack_factory()
    child = _client_pid(stack)
    os.kill(child, signal.SIGKILL)
    assert stack.bridge.popen.wait(timeout=15) == 1, stack.bridge.output()
    output = stack.bridge.output()
    assert f"FRI client process (pid {child}) ended unexpectedly (killed by SIGKILL)" in output, output
