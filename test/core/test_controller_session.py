"""The controller node's bookkeeping of its joint_states (control/node_policies/controller_session.py), without ROS:
repeated states, the watchdog, keeping the goal after a stall, the log lines."""
import numpy as np
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.node_policies.controller_session import ControllerSession
from energy_aware_controller.model.pose import Pose
from energy_aware_controller.config.node_parameters.controller import NODE_PARAMETERS
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q_CLEAR = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])  # clear of walls and joint limits
SETTINGS = {spec.name: spec.default for spec in NODE_PARAMETERS}  # watchdog 50 ms, goal hold 2 s / 0.01 rad
TICK_S = 1e-4  # wall time each booked tick takes
GOAL = Pose.from_position_quaternion([0.45, 0.05, 0.55], [0.0, 1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def controller():
    return EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)


@pytest.fixture
def session(controller):
    return ControllerSession(ControlLoop(controller), dict(SETTINGS))


def tick(session, stamp_s, arrival_s, q=Q_CLEAR, raw=b"state", command=b"command") -> str:
    """One state through the loop and the session as the node books it; returns the line to log."""
    step = session.loop.step(q, np.zeros(7), stamp_s)
    session.answered(raw, command)
    line = session.ticked(step, stamp_s, q, arrival_s, arrival_s + TICK_S)
    session.tick_done(TICK_S)
    return line


def stall(session, now_s) -> str:
    """The watchdog looking at ``now_s``, after the states stopped."""
    return session.watchdog(now_s)


def test_before_the_first_state_the_node_is_stale_and_answers_nothing(session):
    assert session.stale and session.last_problem == "no joint_states received yet"
    assert session.repeated_answer(b"state") is None
    assert session.watchdog(100.0) == ""  # nothing to stop yet
    assert not session.states_flowing(0.0, 1.0)


def test_the_first_state_activates_holding_the_current_pose(session):
    line = tick(session, 10.0, 0.0)
    pose = session.loop.controller.ee_pose(Q_CLEAR)
    assert line == (f"active: holding the current pose {np.round(pose.position_m, 4).tolist()} m, stiffness "
                    f"ramping in over {session.loop.controller.config.stiffness_ramp_s} s")
    assert not session.stale and session.counts["ticks"] == 1 and session.last_step is not None
    assert tick(session, 10.001, 0.001) == ""  # a following tick says nothing


def test_a_repeated_state_is_answered_with_the_last_command_without_a_tick(session):
    tick(session, 10.0, 0.0, raw=b"state 1", command=b"command 1")
    assert session.repeated_answer(b"state 1") == b"command 1"
    assert session.repeated_answer(b"state 2") is None
    session.repeated(0.005)
    assert session.counts["repeated_states"] == 1 and session.counts["ticks"] == 1
    assert session.last_arrival_s == 0.005  # the watchdog counts from the repeated state
    assert stall(session, 0.005 + 0.049) == ""


def test_a_repeated_state_after_the_watchdog_stop_is_not_answered(session):
    tick(session, 10.0, 0.0, raw=b"state 1")
    stall(session, 1.0)
    assert session.repeated_answer(b"state 1") is None


def test_the_watchdog_stops_commanding_after_its_timeout_and_remembers_the_goal(session):
    tick(session, 10.0, 0.0)
    session.loop.set_goal(GOAL)
    assert stall(session, TICK_S + 0.05) == ""  # at the timeout: not yet
    assert not session.stale
    line = stall(session, TICK_S + 0.0601)
    assert line == "joint_states stopped 60 ms ago (watchdog 50 ms): stopped commanding"
    assert session.stale and session.loop.suspended and session.counts["watchdog_stops"] == 1
    assert stall(session, 1.0) == ""  # stopped once
    assert session._stalled[0] == 10.0 and session._stalled[2] is GOAL


def test_the_goal_is_kept_after_a_short_stall_without_motion(session):
    tick(session, 10.0, 0.0)
    session.loop.set_goal(GOAL)
    stall(session, 0.1)
    # 1 s of state time passed (more than the watchdog's 50 ms): the loop re-activates
    line = tick(session, 11.0, 1.0, q=Q_CLEAR + 0.005)
    assert line == (f"resuming after a stall of 1000 ms of state time: the arm moved 0.0050 rad at most, keeping "
                    f"the goal {np.round(GOAL.position_m, 4).tolist()} m, stiffness ramping in over "
                    f"{session.loop.controller.config.stiffness_ramp_s} s")
    assert session.last_step.activated
    assert session.loop.has_user_goal and session.loop.goal is GOAL
    assert session.counts["goals_kept_after_stall"] == 1 and not session.stale


def test_the_goal_is_not_kept_after_motion_across_the_stall(session):
    tick(session, 10.0, 0.0)
    session.loop.set_goal(GOAL)
    stall(session, 0.1)
    line = tick(session, 11.0, 1.0, q=Q_CLEAR + 0.02)
    assert line.startswith("resuming: holding the current pose ")
    assert not session.loop.has_user_goal and session.counts["goals_kept_after_stall"] == 0


def test_the_goal_is_not_kept_after_a_long_stall(session):
    tick(session, 10.0, 0.0)
    session.loop.set_goal(GOAL)
    stall(session, 0.1)
    assert tick(session, 12.5, 3.0).startswith("resuming: holding the current pose ")
    assert not session.loop.has_user_goal


def test_the_goal_hold_settings_are_read_when_the_states_return(session):
    tick(session, 10.0, 0.0)
    session.loop.set_goal(GOAL)
    stall(session, 0.1)
    session.settings = {**SETTINGS, "goal_hold_tolerance_rad": 0.05}
    assert tick(session, 11.0, 1.0, q=Q_CLEAR + 0.02).startswith("resuming after a stall of 1000 ms")


def test_without_a_goal_the_loop_resumes_holding_the_pose(session):
    tick(session, 10.0, 0.0)
    stall(session, 0.1)
    assert tick(session, 11.0, 1.0).startswith("resuming: holding the current pose ")


def test_a_state_clock_that_continued_across_the_stall_keeps_the_loop(session):
    tick(session, 10.0, 0.0)
    session.loop.set_goal(GOAL)
    stall(session, 0.1)
    line = tick(session, 10.001, 1.0)  # the source stalled with its clock: no re-activation
    assert line == ("resuming: the state clock continued across the gap (the source stalled, no robot time was "
                    "lost), keeping the goal")
    assert not session.last_step.activated and session.loop.goal is GOAL
    assert session.counts["goals_kept_after_stall"] == 0


def test_the_largest_gap_between_states_and_the_tick_times_are_taken_per_period(session):
    tick(session, 10.0, 0.0)
    tick(session, 10.001, 0.001)
    tick(session, 10.002, 0.011)  # 9.9 ms after the end of the tick before
    times, gap_s = session.take_period()
    assert times.tolist() == [TICK_S] * 3
    assert gap_s == pytest.approx(0.011 - 0.001 - TICK_S)
    times, gap_s = session.take_period()
    assert times.size == 0 and gap_s == 0.0


def test_the_gap_across_a_watchdog_stop_is_not_counted(session):
    tick(session, 10.0, 0.0)
    stall(session, 0.1)
    tick(session, 11.0, 1.0)
    assert session.take_period()[1] == 0.0


def test_states_flow_while_the_last_is_recent_and_the_node_commands(session):
    tick(session, 10.0, 0.0)
    assert session.states_flowing(0.05, 0.1)
    assert not session.states_flowing(0.2, 0.1)
    stall(session, 0.1)
    assert not session.states_flowing(0.1, 1.0)


def test_state_periods_are_those_between_ticks_of_one_activation(session):
    for i in range(5):
        tick(session, 10.0 + 0.002 * i, 0.002 * i)
    assert list(session.state_periods._periods_s) == pytest.approx([0.002] * 4)
