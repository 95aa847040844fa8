"""A stall of the loop (the controller or the sim frozen for a moment, e.g. by the machine)
must not lose the user's goal when the arm did not move meanwhile: a sim or robot
brakes when commands stop, so its state clock runs on while the arm stands still."""
from __future__ import annotations

import time

import numpy as np
import pytest

from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD

from helpers import IIWA_CONFIG
from energy_aware_controller.processes import running_node
from ros_probe import Probe, ros_init

pytestmark = pytest.mark.ros

Q0 = np.array(IIWA7_START_POSE_RAD)
GOAL = ([0.45, 0.05, 0.62], [0.0, 0.7071068, 0.0, 0.7071068])
PERIOD_S = 0.002


@pytest.fixture
def controller_and_probe():
    ros_init()
    with running_node("controller", ["--ros-args", "--params-file", str(IIWA_CONFIG),
                                     "-p", "goal_hold_timeout_s:=1.0", "-p", "watchdog_timeout_s:=0.15"]) as controller:
        probe = Probe("stall_probe")
        assert controller.wait_for_output("waiting for joint_states", 60.0), controller.output()
        assert probe.spin_until(lambda: probe.state_pub.get_subscription_count() >= 1
                                and probe.goal_pub.get_subscription_count() >= 1, 30.0)
        yield controller, probe
        probe.node.destroy_node()
    import rclpy
    rclpy.try_shutdown()


def stream(probe, q, t_s: float, seconds: float) -> float:
    """States at ``q`` every PERIOD_S of wall and state time from ``t_s``; returns the next time."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        probe.send_state(q, np.zeros(7), t_s)
        t_s += PERIOD_S
        probe.spin_until(lambda: False, PERIOD_S)
    return t_s


def stall_and_resume(controller, probe, stall_s: float, q_after) -> str:
    """Goal, states, a stall of ``stall_s`` (wall and state time), states again; the log after it."""
    t = stream(probe, Q0, 1.0, 0.5)
    probe.send_goal(*GOAL)
    assert controller.wait_for_output("goal received", 10.0), controller.output()
    t = stream(probe, Q0, t, 0.3)
    before = len(controller.output())
    probe.spin_for(stall_s)  # no states: the watchdog (150 ms) stops the controller
    assert "stopped commanding" in controller.output()[before:], controller.output()
    stream(probe, q_after, t + stall_s, 0.5)
    return controller.output()[before:]


def test_a_short_stall_of_a_still_arm_keeps_the_goal(controller_and_probe):
    controller, probe = controller_and_probe
    log = stall_and_resume(controller, probe, 0.5, Q0)
    assert "keeping the goal [0.45, 0.05, 0.62] m" in log, log
    assert "holding the current pose" not in log, log
    assert probe.spin_until(lambda: any(
        {kv.key: kv.value for kv in s.values}.get("goals_kept_after_stall") == "1"
        and {kv.key: kv.value for kv in s.values}.get("goal") == "user" for s in probe.diagnostics), 5.0)


def test_a_stall_across_which_the_arm_moved_drops_the_goal(controller_and_probe):
    controller, probe = controller_and_probe
    moved = Q0 + np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    log = stall_and_resume(controller, probe, 0.5, moved)
    assert "keeping the goal" not in log and "resuming: holding the current pose" in log, log


def test_a_stall_longer_than_the_bound_drops_the_goal(controller_and_probe):
    controller, probe = controller_and_probe
    log = stall_and_resume(controller, probe, 1.5, Q0)
    assert "keeping the goal" not in log and "resuming: holding the current pose" in log, log
