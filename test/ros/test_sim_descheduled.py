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

import numpy as np
import pytest
import rclpy

from helpers import IIWA_CONFIG
from energy_aware_controller.processes import running_node
from ros_probe import DiagnosticsProbe, ros_init, spin_until

pytestmark = pytest.mark.ros

COMMAND_TIMEOUT_S = 0.025
# 3 × the command timeout, and under the sim's 0.1 s limit beyond which it skips ahead
# instead of catching up (then it takes no missed steps at all)
STOP_S = 0.075
STOPS = 3


def total(probe: DiagnosticsProbe, key: str, since: float) -> int:
    """The sum of the sim's diagnostics value ``key`` over the statuses since ``since``."""
    return sum(int(v[key]) for t, v in probe.values_of("sim") if t >= since)


@pytest.fixture
def loop():
    """Real-time sim (a state every 2 ms) and controller, commanding; the sim's diagnostics."""
    ros_init()
    probe = DiagnosticsProbe("descheduled_probe")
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
            assert spin_until(probe.executor, lambda: len(probe.values_of("sim")) >= 5, 30.0), sim.output()
            probe.spin_for(1.0)
            yield sim, controller, probe
    finally:
        probe.close()
        rclpy.try_shutdown()


def deschedule(pid: int, probe: DiagnosticsProbe) -> float:
    """SIGSTOP ``pid`` for STOP_S, STOPS times, 1 s apart; returns when it began (monotonic)."""
    start = time.monotonic()
    for _ in range(STOPS):
        os.kill(pid, signal.SIGSTOP)
        try:
            time.sleep(STOP_S)  # the stimulus: the process held up for STOP_S
        finally:
            os.kill(pid, signal.SIGCONT)
        probe.spin_for(1.0)  # the stimulus's spacing: the stops 1 s apart
    return start


def test_a_descheduled_sim_catches_up_without_a_command_timeout(loop):
    sim, controller, probe = loop
    since = deschedule(sim.pid, probe)
    probe.wait_for_more("sim")  # the last window's diagnostics
    # it did catch up: each stop left ~STOP_S / 2 ms states computed at once, only the newest published
    assert total(probe, "dropped_states", since) >= 10, (probe.values_of("sim")[-3:], sim.output()[-2000:])
    assert total(probe, "command_timeouts", since) == 0, sim.output()[-2000:]
    assert "brakes engaged" not in sim.output(), sim.output()[-2000:]
    assert sim.alive() and controller.alive()


def test_a_descheduled_controller_still_trips_the_command_timeout(loop):
    sim, controller, probe = loop
    since = deschedule(controller.pid, probe)
    probe.wait_for_more("sim")  # the last window's diagnostics
    assert total(probe, "command_timeouts", since) >= 1, sim.output()[-2000:]
    assert "(command timeout): brakes engaged" in sim.output(), sim.output()[-2000:]
    assert sim.alive() and controller.alive()


def test_in_process_the_timeout_counts_published_states_only(monkeypatch):
    """The same rule on the node's own clock (no scheduling noise): a tick 80 steps late,
    after an answered state, takes the steps at once without braking; states published
    unanswered for command_timeout_s (50 steps) then engage the brakes."""
    import energy_aware_controller.nodes.sim_node as sim_node_module
    from energy_aware_controller.nodes.sim_node import SimNode

    ros_init()
    node = SimNode()
    fake_now = {"s": time.monotonic()}

    class FakeTime:
        monotonic = staticmethod(lambda: fake_now["s"])

        def __getattr__(self, name):
            return getattr(time, name)
    monkeypatch.setattr(sim_node_module, "time", FakeTime())
    node._pacer.clock = FakeTime.monotonic
    command = np.zeros(7).astype("<f8")
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray
    raw = serialize_message(Float64MultiArray(data=command.tolist()))
    try:
        assert node.config.command_timeout_s == 0.05 and node._steps_per_publish == 1
        start = node._step_count
        node._pacer.steps_at_wall_start = start

        def tick_at(elapsed_steps: float) -> None:
            # half a step past the boundary: the clock minus the grid's start is then a whole
            # number of steps plus a half whatever the clock reads (at the boundary itself the
            # float difference rounds to either side, depending on the clock's magnitude)
            node._pacer.wall_start = fake_now["s"] - (elapsed_steps + 0.5) * 0.001
            node._realtime_tick()
        node._on_command(raw)                 # the first command: brakes released, one step ahead
        tick_at(1.0)
        assert not node.sim.braked
        node._on_command(raw)                 # answers the state of step 1
        tick_at(80.0)                         # the sim was held up: 78 steps at once, one state
        assert node._step_count == start + 80
        assert not node.sim.braked and node._stats.command_timeouts == 0
        for k in range(1, 49):                # unanswered states, under 50 steps of them
            tick_at(80.0 + k)
        assert not node.sim.braked
        for k in range(49, 53):
            tick_at(80.0 + k)
        assert node.sim.braked and node._stats.command_timeouts == 1
        node._on_command(raw)                 # released; the next state is answered...
        tick_at(134.0)
        assert not node.sim.braked
        # ...the one after is not: the sim is held up before its answer is taken, 80 steps
        # at once count as one period of an unanswered state, no brakes
        tick_at(135.0)
        tick_at(215.0)
        assert not node.sim.braked and node._stats.command_timeouts == 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
