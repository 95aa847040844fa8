"""A stall of the loop (the controller or the sim frozen for a moment, e.g. by the machine)
must not lose the user's goal when the arm did not move meanwhile: a sim or robot
brakes when commands stop, so its state clock runs on while the arm stands still. A
sim restarted at time 0 after such a stop is no stall: the controller starts over."""
from __future__ import annotations

import time

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock

from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.model.robot_model import RobotModel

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


def test_a_sim_restarted_at_time_zero_is_a_restart_not_a_stall():
    """As a sim run does: each state, then /clock at its stamp. The run stops (the watchdog
    trips), a new run starts at t = 0 at another pose: its first state, stamped zero, must
    re-activate holding the new pose, answered with the holding torque. Read as "not
    stamped", it would take the node clock's time (use_sim_time: the old run's last /clock),
    look like the old run resuming after a stall, and pull the new pose to the old goal."""
    ros_init()
    try:
        with running_node("controller", ["--ros-args", "--params-file", str(IIWA_CONFIG), "-p", "use_sim_time:=true",
                                         "-p", "watchdog_timeout_s:=0.15"]) as controller:
            probe = Probe("restart_at_zero_probe")
            clock_pub = probe.node.create_publisher(Clock, "/clock", 10)
            try:
                assert controller.wait_for_output("waiting for joint_states", 60.0), controller.output()
                assert probe.spin_until(lambda: probe.state_pub.get_subscription_count() >= 1
                                        and clock_pub.get_subscription_count() >= 1, 30.0)

                def run(q, t_s: float, seconds: float) -> float:
                    end = time.monotonic() + seconds
                    while time.monotonic() < end:
                        probe.send_state(q, np.zeros(7), t_s)
                        stamp = Clock()
                        stamp.clock.sec, stamp.clock.nanosec = int(t_s), int(round((t_s - int(t_s)) * 1e9))
                        clock_pub.publish(stamp)
                        t_s += PERIOD_S
                        probe.spin_until(lambda: False, PERIOD_S)
                    return t_s

                t = run(Q0, 3.0, 0.5)
                probe.send_goal(*GOAL)
                assert controller.wait_for_output("goal received", 10.0), controller.output()
                run(Q0, t, 0.3)
                # the old run stopped: the watchdog trips
                assert controller.wait_for_output("stopped commanding", 5.0), controller.output()
                probe.spin_for(0.2)  # drain what was in flight
                before_log, before_efforts = len(controller.output()), len(probe.efforts)
                moved = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])  # clear of walls and limits
                run(moved, 0.0, 0.3)  # the new run, from t = 0
                assert probe.spin_until(lambda: len(probe.efforts) > before_efforts, 5.0)
                log = controller.output()[before_log:]
                assert "resuming: holding the current pose" in log, log
                assert "keeping the goal" not in log, log
                holding = RobotModel.from_urdf(iiwa7_urdf_path()).gravity_torque_nm(moved)
                np.testing.assert_allclose(probe.efforts[before_efforts], holding, atol=1e-6)
            finally:
                probe.close()
    finally:
        import rclpy
        rclpy.try_shutdown()
