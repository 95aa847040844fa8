"""The real-time sim's command timeout counts only states the controller was shown.

A sim that is itself descheduled (here: SIGSTOP, then SIGCONT) catches up by taking
the missed steps at once and publishing the newest state; no state went unanswered,
so the brakes stay off. A controller descheduled as long leaves published states
unanswered, and the brakes engage. Judged by the sim's own diagnostics
(``command_timeouts``, ``dropped_states``).
"""
from __future__ import annotations

import os
import signal
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from helpers import IIWA_CONFIG
from process_harness import running_node
from ros_probe import ros_init, spin_until

pytestmark = pytest.mark.ros

COMMAND_TIMEOUT_S = 0.025
# 3 × the command timeout, and under the sim's 0.1 s limit beyond which it skips ahead
# instead of catching up (then it takes no missed steps at all)
STOP_S = 0.075
STOPS = 3


class SimDiagnostics:
    def __init__(self):
        self.node = Node("descheduled_probe")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.values: list[tuple[float, dict]] = []  # (arrival, sim diagnostics values)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith("sim"):
                self.values.append((time.monotonic(), {kv.key: kv.value for kv in status.values}))

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def total(self, key: str, since: float) -> int:
        return sum(int(v[key]) for t, v in self.values if t >= since)

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()


@pytest.fixture
def loop():
    """Real-time sim (a state every 2 ms) and controller, commanding; the sim's diagnostics."""
    ros_init()
    probe = SimDiagnostics()
    sim_args = ["--ros-args", "-p", "clock_mode:=realtime", "-p", "publish_every_n_steps:=2",
                "-p", f"command_timeout_s:={COMMAND_TIMEOUT_S}", "-p", "diagnostics_period_s:=0.1"]
    # a watchdog longer than the stops: the controller answers straight through them
    controller_args = ["--ros-args", "--params-file", str(IIWA_CONFIG), "-p", "loop_period_s:=0.002",
                       "-p", "loop_delay_ticks:=2", "-p", "watchdog_timeout_s:=1.0"]
    try:
        with running_node("sim", sim_args) as sim, running_node("controller", controller_args) as controller:
            assert controller.wait_for_output("active: holding", 120.0), controller.output()
            assert sim.wait_for_output("brakes released", 30.0), sim.output()
            # diagnostics flowing, the loop settled
            assert spin_until(probe.executor, lambda: len(probe.values) >= 5, 30.0), sim.output()
            probe.spin_for(1.0)
            yield sim, controller, probe
    finally:
        probe.close()
        rclpy.try_shutdown()


def deschedule(pid: int, probe: SimDiagnostics) -> float:
    """SIGSTOP ``pid`` for STOP_S, STOPS times, 1 s apart; returns when it began (monotonic)."""
    start = time.monotonic()
    for _ in range(STOPS):
        os.kill(pid, signal.SIGSTOP)
        try:
            time.sleep(STOP_S)
        finally:
            os.kill(pid, signal.SIGCONT)
        probe.spin_for(1.0)
    return start


def test_a_descheduled_sim_catches_up_without_a_command_timeout(loop):
    sim, controller, probe = loop
    since = deschedule(sim.pid, probe)
    probe.spin_for(0.5)  # the last window's diagnostics
    # it did catch up: each stop left ~STOP_S / 2 ms states computed at once, only the newest published
    assert probe.total("dropped_states", since) >= 10, (probe.values[-3:], sim.output()[-2000:])
    assert probe.total("command_timeouts", since) == 0, sim.output()[-2000:]
    assert "brakes engaged" not in sim.output(), sim.output()[-2000:]
    assert sim.alive() and controller.alive()


def test_a_descheduled_controller_still_trips_the_command_timeout(loop):
    sim, controller, probe = loop
    since = deschedule(controller.pid, probe)
    probe.spin_for(0.5)
    assert probe.total("command_timeouts", since) >= 1, sim.output()[-2000:]
    assert "(command timeout): brakes engaged" in sim.output(), sim.output()[-2000:]
    assert sim.alive() and controller.alive()
