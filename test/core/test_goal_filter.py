"""The goal filter (control/goal_filter.py): the first-order response of the spring's rest
pose to a goal step, checked against the closed form e^(−t/τ), and its place in the
ControlLoop: the tick's spring pulls to the filtered goal, the paper's goal with τ = 0."""
import math

import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.goal_filter import filter_share, filtered_goal
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q_CLEAR = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])
START_S = 5.0  # the loop's first state: the filter's Δt is the time since the last one, not since 0
AXIS = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])


def _pose(position, angle_rad=0.0):
    return Pose(np.asarray(position, dtype=float), pin.exp3(angle_rad * AXIS))


def _run(start, goal, ticks, dt_s, tau_s):
    pose = start
    for _ in range(ticks):
        pose = filtered_goal(pose, goal, dt_s, tau_s)
    return pose


@pytest.mark.parametrize("dt_s", [0.001, 0.004])
def test_a_step_decays_as_exp_minus_t_over_tau_at_any_tick_rate(dt_s):
    tau_s, elapsed_s = 0.02, 0.04
    start, goal = _pose([0.4, 0.0, 0.6]), _pose([0.5, 0.1, 0.5], 0.8)
    pose = _run(start, goal, int(round(elapsed_s / dt_s)), dt_s, tau_s)
    remaining = math.exp(-elapsed_s / tau_s)
    np.testing.assert_allclose(pose.position_m, goal.position_m + remaining * (start.position_m - goal.position_m),
                               atol=1e-12)
    # the rotation left is the same axis, the angle e^(−t/τ) of the step's
    left = pin.log3(pose.rotation.T @ goal.rotation)
    np.testing.assert_allclose(left, remaining * 0.8 * AXIS, atol=1e-9)
    np.testing.assert_allclose(pose.rotation.T @ pose.rotation, np.eye(3), atol=1e-12)


def test_one_tick_covers_the_share_one_minus_exp():
    assert filter_share(0.001, 0.02) == pytest.approx(1.0 - math.exp(-0.05), rel=1e-12)
    assert filter_share(0.001, 0.0) == 1.0
    start, goal = _pose([0.0, 0.0, 0.0]), _pose([0.1, 0.0, 0.0])
    assert filtered_goal(start, goal, 0.001, 0.02).position_m[0] == pytest.approx(0.1 * (1.0 - math.exp(-0.05)))


def test_zero_time_constant_is_the_goal_itself_and_a_settled_filter_snaps_to_it():
    start, goal = _pose([0.4, 0.0, 0.6]), _pose([0.5, 0.1, 0.5], 0.8)
    assert filtered_goal(start, goal, 0.001, 0.0) is goal
    assert filtered_goal(_pose(goal.position_m + 1e-10, 0.8), goal, 0.001, 0.02) is goal


def _loop(tau_s):
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        "goal_filter_time_constant_s": tau_s, "stiffness_ramp_s": 0.0}, urdf_path=IIWA_URDF)
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, np.zeros(7), START_S)
    return controller, loop


def test_the_tick_pulls_to_the_filtered_goal():
    controller, loop = _loop(0.02)
    held = loop.goal
    goal = Pose(held.position_m + np.array([0.0, 0.02, -0.02]), held.rotation)  # ½ K |Δp|² = 0.8 J < E_max
    loop.set_goal(goal)
    step = loop.step(Q_CLEAR, np.zeros(7), START_S + 0.001)
    share = 1.0 - math.exp(-0.001 / 0.02)
    np.testing.assert_allclose(loop.filtered_goal.position_m, held.position_m + share * (goal.position_m
                                                                                         - held.position_m))
    assert loop.goal is goal  # the goal a user set is what the loop reports as its goal
    reference = controller.compute_checked(Q_CLEAR, np.zeros(7), loop.filtered_goal, 1.0)
    assert step.tick.u_spring_j == pytest.approx(reference.u_spring_j, rel=1e-12)
    # the spring stretched by the share of the step, U by its square
    full = controller.compute_checked(Q_CLEAR, np.zeros(7), goal, 1.0)
    assert step.tick.u_spring_j == pytest.approx(share ** 2 * full.u_spring_j, rel=1e-6)


@pytest.mark.parametrize("offset_m, angle_rad", [((0.0, 0.035, -0.035), 0.0), ((0.0, 0.0, 0.0), 0.25)])
def test_a_step_the_energy_bound_caps_is_taken_at_once(offset_m, angle_rad):
    """½ K_t |Δp|² = 2.45 J, ½ K_r θ² = 3.1 J: more than E_max = 2 J, so the step acts at
    once (its λ-scaled pull is less than the peak a filtered approach would pass)."""
    controller, loop = _loop(0.02)
    held = loop.goal
    goal = Pose(held.position_m + np.array(offset_m), held.rotation @ pin.exp3(angle_rad * AXIS))
    loop.set_goal(goal)
    loop.step(Q_CLEAR, np.zeros(7), START_S + 0.001)
    assert loop.filtered_goal is goal
    smaller = Pose(held.position_m + 0.5 * np.array(offset_m), held.rotation @ pin.exp3(0.5 * angle_rad * AXIS))
    _, loop = _loop(0.02)
    loop.set_goal(smaller)
    loop.step(Q_CLEAR, np.zeros(7), START_S + 0.001)
    assert loop.filtered_goal is not smaller


def test_the_papers_goal_with_zero_time_constant():
    controller, loop = _loop(0.0)
    goal = Pose(loop.goal.position_m + np.array([0.0, 0.05, -0.05]), loop.goal.rotation)
    loop.set_goal(goal)
    step = loop.step(Q_CLEAR, np.zeros(7), START_S + 0.001)
    assert loop.filtered_goal is goal
    assert step.tick.u_spring_j == pytest.approx(controller.compute_checked(Q_CLEAR, np.zeros(7), goal,
                                                                            1.0).u_spring_j, rel=1e-12)


def test_reactivation_starts_the_filter_at_the_held_pose():
    _, loop = _loop(0.02)
    loop.set_goal(Pose(loop.goal.position_m + 0.05, loop.goal.rotation))
    loop.step(Q_CLEAR, np.zeros(7), START_S + 0.001)
    loop.deactivate()
    q_other = Q_CLEAR + 0.1
    loop.step(q_other, np.zeros(7), START_S + 0.002)
    assert loop.filtered_goal is loop.goal
    np.testing.assert_allclose(loop.goal.position_m, loop.controller.ee_pose(q_other).position_m)
