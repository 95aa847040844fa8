"""The controller node alone over real DDS: bad inputs, parameters, watchdog, topics.

The test plays the robot (publishes joint_states with advancing stamps) so every case
is deterministic; the closed loop with the simulator is in test_closed_loop.py.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus

from energy_aware_controller.control.controller import ENERGY_LABELS
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.processes import running_node
from helpers import IIWA_CONFIG, WATCHDOG_LINE, assert_trip_within_bounds, wait_for_watchdog_trip
from ros_probe import JOINTS, Probe, ros_init

pytestmark = pytest.mark.ros

CONFIG = str(IIWA_CONFIG)
Q0 = np.array(IIWA7_START_POSE_RAD)


@pytest.fixture(scope="module")
def controller_and_probe():
    ros_init()
    with running_node("controller", ["--ros-args", "--params-file", CONFIG,
                                     "-p", "watchdog_timeout_s:=0.2"]) as process:
        probe = Probe("controller_test_probe")
        clock = {"t": 10.0}

        def tick(n=1, q=Q0, dq=None, **kw):
            dq = np.zeros(7) if dq is None else dq
            for _ in range(n):
                clock["t"] += 0.001
                probe.send_state(q, dq, clock["t"], **kw)
                probe.spin_for(0.002)

        assert probe.spin_until(lambda: probe.state_pub.get_subscription_count() > 0, 20.0), process.output()
        probe.tick = tick
        probe.clock = clock
        tick(20)
        assert probe.spin_until(lambda: len(probe.efforts) >= 5, 10.0), process.output()
        yield process, probe
        probe.close()
    rclpy.try_shutdown()


def commands_during(probe, action) -> list[np.ndarray]:
    """The commands that ``action`` brings about: what arrives in an observation window
    after it (a refused state must bring none, so there is no condition to wait on)."""
    probe.spin_for(0.2)  # what earlier ticks brought about arrives first
    before = len(probe.efforts)
    action()
    probe.spin_for(0.3)
    return probe.efforts[before:]


def assert_still_answering(process, probe) -> None:
    """More states get finite commands: the node survived what came before."""
    before = len(probe.efforts)
    probe.tick(5)
    assert probe.spin_until(lambda: len(probe.efforts) > before, 5.0), process.output()[-3000:]
    assert process.alive() and np.isfinite(probe.efforts[-1]).all()


def test_holds_pose_at_start_and_publishes_every_topic(controller_and_probe):
    process, probe = controller_and_probe
    before = len(probe.efforts)
    probe.tick(50)
    assert probe.spin_until(lambda: len(probe.efforts) > before and probe.walls, 5.0), process.output()[-3000:]
    assert probe.energy_labels == ",".join(ENERGY_LABELS)
    assert all(len(e) == 10 for e in probe.energy)
    assert probe.constraint_labels[:2] == ["distance:link_2", "distance:link_3"]
    assert len(probe.constraints[-1]) == len(probe.constraint_labels)
    # at rest at the held pose: the command is the gravity torque, no jump
    from energy_aware_controller.model.robot_model import RobotModel
    from energy_aware_controller.description import iiwa7_urdf_path
    gravity = RobotModel.from_urdf(iiwa7_urdf_path()).gravity_torque_nm(Q0)
    np.testing.assert_allclose(probe.efforts[-1], gravity, atol=1e-6)
    assert probe.walls and len(probe.walls[-1].markers) == 1 + 3 * 3


@pytest.mark.parametrize("case, kwargs, log", [
    ("missing joint", dict(names=JOINTS[:6], q=Q0[:6], dq=np.zeros(6)), "missing joints ['A7']"),
    ("duplicate names", dict(names=JOINTS[:6] + ["A1"]), "duplicate joint names ['A1']"),
    ("NaN position", dict(q=np.where(np.arange(7) == 2, np.nan, Q0)), "must be finite"),
    ("inf velocity", dict(dq=np.where(np.arange(7) == 0, np.inf, 0.0)), "joint velocities dq must be finite"),
    ("no velocities", dict(dq=[]), "velocities are required"),
])
def test_bad_joint_states_refused_with_a_clear_line(controller_and_probe, case, kwargs, log):
    process, probe = controller_and_probe
    sent = commands_during(probe, lambda: probe.tick(3, **kwargs))
    assert sent == [], f"{case}: a command was sent for a bad state"
    assert process.wait_for_output(log, 5.0), process.output()[-3000:]
    assert_still_answering(process, probe)


def test_extra_joints_and_any_order_accepted(controller_and_probe):
    process, probe = controller_and_probe
    order = [6, 0, 5, 1, 4, 2, 3]
    names = [JOINTS[i] for i in order] + ["gripper"]
    sent = commands_during(probe, lambda: probe.tick(3, names=names, q=list(Q0[order]) + [0.01],
                                                     dq=[0.0] * 8))
    assert len(sent) == 3
    np.testing.assert_allclose(sent[-1], probe.efforts[-4], atol=1e-6)


def test_time_going_backwards_and_duplicates_refused(controller_and_probe):
    """The same state again (a lockstep sim repeating a state it got no answer to) gets the
    same answer again; a different state with a stamp that does not advance is refused."""
    process, probe = controller_and_probe

    def active_then_repeat():
        probe.tick(5)
        probe.spin_for(0.05)
        t = probe.clock["t"]
        probe.send_state(Q0, np.zeros(7), t)          # the last state again: answered again
        probe.spin_for(0.05)
        probe.send_state(Q0 + 0.01, np.zeros(7), t)   # another state, same stamp: refused
        probe.spin_for(0.05)
        probe.send_state(Q0, np.zeros(7), t - 0.01)   # out of order: refused
    sent = commands_during(probe, active_then_repeat)
    assert len(sent) == 6
    np.testing.assert_array_equal(sent[-1], sent[-2])
    assert process.wait_for_output("does not advance", 5.0)


@pytest.mark.parametrize("goal, log", [
    (dict(position=[0.4, 0.0, 0.6], quaternion_xyzw=[0, 0, 0, 1], frame_id="world"),
     "frame_id 'world' is not the base frame 'link_0'"),
    (dict(position=[0.4, float("nan"), 0.6], quaternion_xyzw=[0, 0, 0, 1]), "position must be 3 finite"),
    (dict(position=[0.4, 0.0, 0.6], quaternion_xyzw=[0, 0, 0, 0]), "zero norm"),
    (dict(position=[0.4, 0.0, 0.6], quaternion_xyzw=[0, float("nan"), 0, 1]), "must be 4 finite"),
])
def test_bad_goals_refused(controller_and_probe, goal, log):
    process, probe = controller_and_probe
    probe.send_goal(**goal)
    assert process.wait_for_output(log, 5.0), process.output()[-3000:]
    assert_still_answering(process, probe)


def test_far_goal_accepted_and_energy_bounded(controller_and_probe):
    process, probe = controller_and_probe
    probe.send_goal([2.0, 2.0, 2.0], [0, 0, 0, 1])  # out of reach: the energy budget makes it safe
    probe.spin_for(0.2)  # the goal's way to the node (it is not echoed: nothing to wait on)
    probe.tick(600)  # past the stiffness ramp
    lam = ENERGY_LABELS.index("lambda")
    assert probe.spin_until(lambda: probe.energy[-1][lam] < 0.01, 5.0), probe.energy[-1]
    energy = probe.energy[-1]
    assert energy[ENERGY_LABELS.index("lambda")] < 0.01
    assert probe.stored_energy()[-1] <= 2.0 * 1.0001
    assert np.isfinite(probe.efforts[-1]).all()


def test_parameters_change_at_runtime_and_bad_ones_are_refused(controller_and_probe):
    process, probe = controller_and_probe
    result = probe.set_parameter("energy_limit_j", 1.0)
    assert result.successful, result.reason
    probe.tick(3)
    e_max = ENERGY_LABELS.index("E_max")
    assert probe.spin_until(lambda: probe.energy[-1][e_max] == 1.0, 5.0), probe.energy[-1]
    for name, value, reason in [("energy_limit_j", -1.0, "energy_limit_j out of range"),
                                ("stiffness.translational_n_per_m", [2000.0, -5.0, 2000.0], "positive definite"),
                                ("walls.C2.corners_m", [0.5, 1, 0.9, 0.5, 1, 0.9, -1, -1, 0.9, -1, 1, 0.9], "C2"),
                                ("base_frame", "world", "read-only")]:
        result = probe.set_parameter(name, value)
        assert not result.successful, name
        assert reason.lower() in result.reason.lower(), result.reason
    before = len(probe.energy)
    probe.tick(3)
    assert probe.spin_until(lambda: len(probe.energy) > before, 5.0)
    assert probe.energy[-1][ENERGY_LABELS.index("E_max")] == 1.0  # the old value was kept
    walls_before = len(probe.walls)
    assert probe.set_parameter("walls.C3.enabled", False).successful
    assert probe.spin_until(lambda: len(probe.walls) > walls_before, 5.0)
    assert any("disabled" in m.text for m in probe.walls[-1].markers)
    assert probe.set_parameter("walls.C3.enabled", True).successful
    assert probe.set_parameter("energy_limit_j", 2.0).successful


def states_for(probe, seconds: float) -> None:
    """Keep joint_states flowing for ``seconds`` (the node logs a repeated line at most once
    a second: after this the next watchdog trip is logged)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        probe.tick(5)


def test_watchdog_stops_and_resumes_commanding(controller_and_probe):
    process, probe = controller_and_probe
    states_for(probe, 1.2)
    trips = len(WATCHDOG_LINE.findall(process.output()))
    age_s, timeout_s = wait_for_watchdog_trip(process, probe, trips, 5.0)  # no states: the watchdog trips
    assert timeout_s == 0.2
    assert_trip_within_bounds(age_s, timeout_s)
    assert probe.spin_until(lambda: probe.diagnostics and probe.diagnostics[-1].level == DiagnosticStatus.ERROR,
                            3.0)
    before = len(probe.efforts)
    probe.spin_for(0.3)  # an observation window: nothing may come in it
    assert len(probe.efforts) == before  # nothing sent while stale
    probe.tick(20)
    assert probe.spin_until(lambda: len(probe.efforts) > before, 5.0), process.output()[-2000:]
    assert process.wait_for_output("resuming", 5.0)
    for _ in range(300):  # keep the states flowing while diagnostics catch up
        probe.tick(5)
        if probe.diagnostics[-1].level != DiagnosticStatus.ERROR:
            break
    assert probe.diagnostics[-1].level != DiagnosticStatus.ERROR
    # a runtime change of the timeout reaches the watchdog (its check period follows it)
    def watchdog_stops() -> int:
        values = {v.key: v.value for v in probe.diagnostics[-1].values}
        return int(values["watchdog_stops"])
    assert probe.set_parameter("watchdog_timeout_s", 0.1).successful
    probe.tick(20)
    probe.spin_for(0.3)
    stops = watchdog_stops()
    for _ in range(10):  # 15 ms gaps: never stale with 0.1 s
        probe.tick(1)
        probe.spin_for(0.015)
    assert watchdog_stops() == stops
    states_for(probe, 1.2)
    trips = len(WATCHDOG_LINE.findall(process.output()))
    age_s, timeout_s = wait_for_watchdog_trip(process, probe, trips, 5.0)
    assert timeout_s == 0.1
    assert_trip_within_bounds(age_s, timeout_s)
    assert probe.spin_until(lambda: watchdog_stops() > stops, 3.0), process.output()[-2000:]
    assert probe.set_parameter("watchdog_timeout_s", 0.2).successful
    probe.tick(20)


def test_a_state_period_other_than_loop_period_is_reported(controller_and_probe):
    """States every 2 ms to a controller whose stability caps assume loop_period_s = 1 ms
    (FRI at a 2 ms send period with the 1 ms default): a WARN naming both periods and the
    parameter, one log line; back at 1 ms the warning goes and the log says so."""
    process, probe = controller_and_probe

    def values():
        return {v.key: v.value for v in probe.diagnostics[-1].values}

    def states_every(period_s: float, predicate) -> bool:
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            for _ in range(5):
                probe.clock["t"] += period_s
                probe.send_state(Q0, np.zeros(7), probe.clock["t"])
                probe.spin_for(0.002)
            if probe.diagnostics and predicate():
                return True
        return False

    assert states_every(0.001, lambda: values().get("state_period_median_ms") == "1"), values()
    assert "loop_period_s" not in probe.diagnostics[-1].message
    assert states_every(0.002, lambda: "loop_period_s" in probe.diagnostics[-1].message), process.output()[-2000:]
    status = probe.diagnostics[-1]
    assert status.level == DiagnosticStatus.WARN
    assert "joint_states arrive every 2 ms (median) but loop_period_s is 1 ms" in status.message
    assert values()["state_period_median_ms"] == "2"
    assert values()["assumed_loop_period_ms"] == "2"  # the caps follow the slower states
    assert process.wait_for_output("joint_states arrive every 2 ms (median) but loop_period_s is 1 ms", 2.0)
    assert states_every(0.001, lambda: "loop_period_s" not in probe.diagnostics[-1].message)
    assert process.wait_for_output("joint_states period 1 ms matches loop_period_s again", 2.0)
    assert values()["assumed_loop_period_ms"] == "1"
    assert process.output().count("joint_states arrive every") == 1  # one line, not one per diagnostics
