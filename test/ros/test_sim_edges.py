"""The sim's edges: the viewer without a display, states dropped while catching up with
real time (counted in its diagnostics), /clock in the sim's namespace."""
from __future__ import annotations

import os
import signal
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from energy_aware_controller.processes import running_node
from ros_probe import ros_init, spin_until

pytestmark = pytest.mark.ros

START_TIMEOUT_S = 60.0


@pytest.fixture(scope="module")
def probe_node():
    ros_init()
    node = rclpy.create_node("sim_edges_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def test_viewer_without_a_display_runs_headless(probe_node):
    node, executor = probe_node
    states = []
    subscription = node.create_subscription(JointState, "/headless/joint_states", states.append, 10)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["DISPLAY"] = ""
    try:
        with running_node("sim", ["--ros-args", "-r", "__ns:=/headless", "-p", "viewer:=true"],
                          env=env) as sim:
            assert spin_until(executor, lambda: len(states) >= 20 or not sim.alive(), START_TIMEOUT_S), sim.output()
            assert sim.alive(), sim.output()
            log = sim.output()
    finally:
        node.destroy_subscription(subscription)
    assert "viewer requested but unavailable" in log and "running headless" in log, log
    assert "could not initialize GLFW" in log, log


def test_states_dropped_catching_up_are_counted(probe_node):
    node, executor = probe_node
    dropped = []

    def on_diagnostics(msg):
        for status in msg.status:
            if status.name.startswith("sim") and status.hardware_id == "mujoco":
                values = {kv.key: kv.value for kv in status.values}
                if "dropped_states" in values:
                    dropped.append((int(values["dropped_states"]), status.message))

    subscription = node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
    try:
        with running_node("sim", ["--ros-args", "-r", "__ns:=/dropping", "-p", "diagnostics_period_s:=0.1"]) as sim:
            assert spin_until(executor, lambda: len(dropped) >= 3, START_TIMEOUT_S), sim.output()
            # realtime, 1 ms per state: stopped for 60 ms (below the 0.1 s after which it
            # skips ahead), it then takes ~60 steps at once and publishes only the newest
            for _ in range(3):
                sim.signal_group(signal.SIGSTOP)
                time.sleep(0.06)  # the stimulus: the sim held up for 60 ms
                sim.signal_group(signal.SIGCONT)
                # running again before the next stop: three more diagnostics windows (one
                # of them may have been due while it was stopped)
                resumed = len(dropped)
                assert spin_until(executor, lambda resumed=resumed: len(dropped) >= resumed + 3, 10.0), sim.output()
            count = len(dropped)
            assert spin_until(executor, lambda: len(dropped) >= count + 2, 10.0)
            assert sim.alive(), sim.output()
    finally:
        node.destroy_subscription(subscription)
    total = sum(n for n, _ in dropped)
    assert total >= 30, dropped
    assert any(n > 0 and f"dropped {n} states" in message for n, message in dropped), dropped


def test_clock_in_the_sim_namespace_lets_two_sims_share_a_domain(probe_node):
    node, executor = probe_node
    clocks = {"/a": [], "/b": []}
    subscriptions = [node.create_subscription(Clock, f"{ns}/clock", clocks[ns].append, 10) for ns in clocks]
    global_clock = []
    subscriptions.append(node.create_subscription(Clock, "/clock", global_clock.append, 10))
    try:
        with running_node("sim", ["--ros-args", "-r", "__ns:=/a", "-p", "clock_topic:=clock"]) as a, \
                running_node("sim", ["--ros-args", "-r", "__ns:=/b", "-p", "clock_topic:=clock"]) as b:
            assert spin_until(executor, lambda: all(len(c) >= 10 for c in clocks.values()), START_TIMEOUT_S), (
                a.output(), b.output())
            assert spin_until(executor, lambda: False, 0.5) is False
    finally:
        for subscription in subscriptions:
            node.destroy_subscription(subscription)
    assert not global_clock, "a namespaced clock_topic still published on /clock"
    for samples in clocks.values():  # each sim's own, advancing clock
        times = [c.clock.sec + c.clock.nanosec * 1e-9 for c in samples]
        assert times == sorted(times) and times[-1] > times[0]
