"""The ControlLoop's state across steps: the resume rule after a suspension, λ, β and the
motion scale carried from step to step (their change is limited per tick), the restart
boundary, goals scheduled in the state clock's time, and a controller swapped in
without re-activating."""
from dataclasses import replace

import numpy as np
import pytest

from energy_aware_controller.control import EnergyAwareController, InputError
from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q_CLEAR = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])  # every point ≥ 0.16 m from every wall
Q_OTHER = np.array([0.3, -0.3, -0.2, -1.7, 0.1, 1.3, 0.4])  # also clear of walls and limits
REST = np.zeros(7)
DT_S = 0.001  # the configured loop_period_s: the per-tick rates below are per this period


@pytest.fixture(scope="module")
def controller():
    """No gravity, Coriolis, ramp, goal filter or goal torque ramp: the spring alone, its
    goal taken at once. The stability caps on (the default): they hold β and scale the
    motion torque."""
    return EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        "compensate_gravity": False, "compensate_coriolis": False, "stiffness_ramp_s": 0.0,
        "goal_filter_time_constant_s": 0.0, "motion_torque_rise_nm_per_s": 0.0}, urdf_path=IIWA_URDF)


def offset_goal(controller, q, offset_m):
    ee = controller.ee_pose(q)
    return Pose(ee.position_m + np.asarray(offset_m, dtype=float), ee.rotation)


def scales(step_or_tick):
    tick = getattr(step_or_tick, "tick", step_or_tick)
    return np.array((tick.lam, tick.motion_scale, tick.beta))


# -- λ, the motion scale and β carried across steps ------------------------------------------------
def test_lambda_falls_at_once_and_rises_by_the_configured_rate_per_step(controller):
    rise = controller.config.scale_rise_per_s * controller.config.loop_period_s
    assert rise == pytest.approx(0.01) and controller.config.energy_limit_j == 2.0
    loop = ControlLoop(controller)
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.1, 0.0, 0.0]))  # U ≫ E_max: λ < 1
    lam_far = loop.step(Q_CLEAR, REST, 1.0).tick.lam
    assert 0.1 < lam_far < 0.5
    for k in range(1, 3):
        assert loop.step(Q_CLEAR, REST, 1.0 + k * DT_S).tick.lam == pytest.approx(lam_far, rel=1e-12)
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.01, 0.0, 0.0]))  # U ≪ E_max: λ = 1 for a fresh tick
    assert controller.compute(Q_CLEAR, REST, loop.goal).lam == 1.0
    lam = [loop.step(Q_CLEAR, REST, 1.0 + k * DT_S).tick.lam for k in range(3, 13)]
    np.testing.assert_allclose(lam, lam_far + rise * np.arange(1, 11), rtol=1e-9)
    # and falls at once: the far goal again
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.1, 0.0, 0.0]))
    assert loop.step(Q_CLEAR, REST, 1.0 + 13 * DT_S).tick.lam == pytest.approx(lam_far, rel=1e-12)


def _spring_velocity(controller, loop, speed_rad_per_s):
    """A joint velocity along the spring's joint torque (the spring does positive work)."""
    tau = controller.compute(Q_CLEAR, REST, loop.goal).motion_torque_nm
    return speed_rad_per_s * tau / np.linalg.norm(tau)


def test_beta_and_the_motion_scale_move_by_the_power_cap_rate_per_step(controller):
    rate = controller.config.power_cap_rate_per_s * controller.config.loop_period_s
    assert rate == pytest.approx(0.02)
    loop = ControlLoop(controller)
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.02, 0.0, 0.0]))
    np.testing.assert_allclose(scales(loop.step(Q_CLEAR, REST, 2.0)), [1.0, 1.0, 1.0])
    fast = _spring_velocity(controller, loop, 0.3)
    free = controller.compute(Q_CLEAR, fast, loop.goal)  # no last step: eq. (15)'s values at once
    assert free.beta > 1.5 and free.motion_scale < 0.7
    steps = [scales(loop.step(Q_CLEAR, fast, 2.0 + k * DT_S)) for k in range(1, 6)]
    k = np.arange(1, 6)
    np.testing.assert_allclose([s[2] for s in steps], 1.0 + rate * k, rtol=1e-9)  # β rises by the rate
    np.testing.assert_allclose([s[1] for s in steps], 1.0 - rate * k, rtol=1e-9)  # the scale falls by it
    slow = _spring_velocity(controller, loop, 0.05)  # eq. (15) now wants β = 1, scale 1: back by the rate
    back = [scales(loop.step(Q_CLEAR, slow, 2.0 + k * DT_S)) for k in range(6, 9)]
    np.testing.assert_allclose([s[2] for s in back], 1.1 - rate * np.arange(1, 4), rtol=1e-9)
    np.testing.assert_allclose([s[1] for s in back], 0.9 + rate * np.arange(1, 4), rtol=1e-9)


def test_each_step_is_the_tick_with_the_last_steps_scales(controller):
    """The oracle of the two tests above: step k is the controller's tick given step k−1's
    (λ, motion scale, β), and a (re-)activation starts without them (values at once)."""
    loop = ControlLoop(controller)
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.08, 0.02, 0.0]))
    previous = loop.step(Q_CLEAR, REST, 3.0)
    velocities = [_spring_velocity(controller, loop, v) for v in (0.3, 0.3, 0.1, 0.0, 0.4)]
    for k, dq in enumerate(velocities, start=1):
        step = loop.step(Q_CLEAR, dq, 3.0 + k * DT_S)
        expected = controller.compute_checked(Q_CLEAR, dq, loop.filtered_goal, 1.0, DT_S, previous.tick.task_nm,
                                              controller.config.torque_rate_limit_nm_per_s * DT_S,
                                              scales(previous))
        np.testing.assert_allclose(scales(step), scales(expected), rtol=1e-12)
        np.testing.assert_allclose(step.torque_nm, expected.command_nm, rtol=1e-12, atol=1e-12)
        previous = step
    # re-activated (the goal given again): the first step takes eq. (15)'s values at once
    fast = _spring_velocity(controller, loop, 0.3)
    goal = loop.goal
    loop.deactivate()
    loop.set_goal(goal)
    restarted = loop.step(Q_CLEAR, fast, 3.01)
    assert restarted.activated
    np.testing.assert_allclose(scales(restarted), scales(controller.compute(Q_CLEAR, fast, goal)), rtol=1e-12)
    assert restarted.tick.beta > 1.5


# -- the loop's state before, during and after activation ------------------------------------------
def test_a_new_loop_has_no_goal_and_is_inactive(controller):
    loop = ControlLoop(controller)
    assert loop.goal is None and loop.filtered_goal is None
    assert loop.active is False and loop.has_user_goal is False and loop.suspended is False
    assert loop.pending_goals == 0
    first = loop.step(Q_CLEAR, REST, 0.5)
    assert first.activated is True and loop.active is True
    later = loop.step(Q_CLEAR, REST, 0.501)
    assert later.activated is False
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.0, 0.01, 0.0]))
    assert loop.has_user_goal is True
    loop.deactivate()
    assert loop.active is False and loop.has_user_goal is False


# -- the resume rule after suspend ----------------------------------------------------------------
def _running(controller, t0=4.0):
    """A loop holding a user goal, several steps into its activation."""
    loop = ControlLoop(controller)
    goal = offset_goal(controller, Q_CLEAR, [0.0, 0.03, 0.0])
    loop.set_goal(goal)
    for k in range(4):
        loop.step(Q_CLEAR, REST, t0 + k * DT_S)
    return loop, goal, t0 + 3 * DT_S


@pytest.mark.parametrize("gap_s", [0.001, 0.125, 0.25])
def test_a_stalled_source_carries_on_after_a_suspension(controller, gap_s):
    """The next state advanced by no more than the gap given to suspend (0.25 s, the bound
    included): the loop carries on, its goal kept and no re-activation."""
    loop, goal, last = _running(controller)
    before = loop.step(Q_CLEAR, REST, last + DT_S)
    loop.suspend(0.25)
    assert loop.suspended
    step = loop.step(Q_CLEAR, REST, last + DT_S + gap_s)
    assert not step.activated and not loop.suspended and loop.active
    assert loop.goal is goal and loop.has_user_goal
    np.testing.assert_allclose(step.torque_nm, before.torque_nm, atol=1e-9)


@pytest.mark.parametrize("gap_s", [0.2501, 3.0, 0.0, -0.001, -0.3])
def test_after_a_suspension_time_passed_or_a_restart_reactivates(controller, gap_s):
    """More time than the suspension allowed (robot time passed without states), or a state
    that does not advance (a restart, also by less than restart_jump_s): re-activated,
    the goal dropped, the pose found held — and no error for the non-advancing time."""
    loop, goal, last = _running(controller)
    loop.suspend(0.25)
    step = loop.step(Q_OTHER, REST, last + gap_s)
    assert step.activated and loop.active and not loop.suspended and not loop.has_user_goal
    np.testing.assert_allclose(loop.goal.position_m, controller.ee_pose(Q_OTHER).position_m, atol=1e-12)
    assert not loop.step(Q_OTHER, REST, last + gap_s + DT_S).activated


def test_suspend_before_activation_or_after_deactivate_does_nothing(controller):
    loop = ControlLoop(controller)
    loop.suspend(0.25)
    assert not loop.suspended
    loop, goal, last = _running(controller)
    loop.suspend(0.25)
    loop.deactivate()
    assert not loop.suspended and not loop.active


def test_without_suspend_a_gap_in_time_does_not_reactivate(controller):
    loop, goal, last = _running(controller)
    step = loop.step(Q_CLEAR, REST, last + 5.0)  # only suspend() makes a gap a reason to start over
    assert not step.activated and loop.goal is goal


# -- the restart boundary --------------------------------------------------------------------------
def test_a_jump_back_of_exactly_restart_jump_s_is_refused_not_a_restart(controller):
    loop = ControlLoop(controller, restart_jump_s=0.5)
    loop.step(Q_CLEAR, REST, 4.75)
    loop.step(Q_CLEAR, REST, 5.0)
    with pytest.raises(InputError, match=r"^state time 4\.500000 s does not advance past 5\.000000 s "
                                         r"\(duplicate or out-of-order message\)$"):
        loop.step(Q_CLEAR, REST, 4.5)
    assert loop.step(Q_OTHER, REST, 4.25).activated  # more than 0.5 s back: a restart


def test_restart_jump_s_is_the_loops_setting(controller):
    loop = ControlLoop(controller, restart_jump_s=2.0)
    loop.step(Q_CLEAR, REST, 5.0)
    loop.step(Q_CLEAR, REST, 5.001)
    with pytest.raises(InputError, match="does not advance"):
        loop.step(Q_CLEAR, REST, 4.0)  # 1 s back: within 2 s, a stale message
    assert loop.step(Q_OTHER, REST, 2.9).activated


# -- bad states name what is wrong -----------------------------------------------------------------
def test_bad_joint_vectors_are_named(controller):
    loop = ControlLoop(controller)
    with pytest.raises(InputError, match=r"^joint positions q must have 7 values, got shape \(6,\)$"):
        loop.step(np.zeros(6), REST, 0.0)
    with pytest.raises(InputError, match=r"^joint velocities dq must be finite, got "):
        loop.step(Q_CLEAR, [0.0] * 6 + [np.nan], 0.0)
    with pytest.raises(InputError, match=r"^state time must be finite, got nan$"):
        loop.step(Q_CLEAR, REST, float("nan"))
    assert not loop.active


# -- a small torque rate limit ---------------------------------------------------------------------
def test_a_rate_limit_below_one_n_m_per_s_still_limits(controller):
    """0.5 N m/s: each joint's task torque changes by at most 0.5 mN m per 1 ms tick."""
    rate = 0.5
    loop = ControlLoop(EnergyAwareController(replace(controller.config, torque_rate_limit_nm_per_s=rate),
                                             controller.robot))
    loop.step(Q_CLEAR, REST, 0.0)
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.0, 0.05, 0.03]))
    last = np.zeros(7)
    for k in range(1, 4):
        step = loop.step(Q_CLEAR, REST, k * DT_S)
        pulled = np.abs(step.tick.torque_unsaturated_nm - last) > rate * DT_S
        assert pulled.sum() >= 5 and np.abs(step.tick.torque_unsaturated_nm - last).max() > 1.0
        np.testing.assert_allclose(np.abs(step.torque_nm - last)[pulled], rate * DT_S, rtol=1e-6)
        np.testing.assert_array_equal(step.rate_limited_joints, pulled)
        last = step.torque_nm


# -- goals scheduled in the state clock's time ------------------------------------------------------
def test_scheduled_goals_take_effect_at_the_first_step_reaching_their_time(controller):
    loop = ControlLoop(controller)
    first = offset_goal(controller, Q_CLEAR, [0.01, 0.0, 0.0])
    second = offset_goal(controller, Q_CLEAR, [0.0, 0.01, 0.0])
    third = offset_goal(controller, Q_CLEAR, [0.0, 0.0, 0.01])
    loop.schedule_goal(second, 1.003)  # out of order: kept sorted by time
    loop.schedule_goal(first, 1.0015)
    loop.schedule_goal(third, 1.006)
    assert loop.pending_goals == 3
    loop.step(Q_CLEAR, REST, 1.0)
    assert not loop.has_user_goal and loop.pending_goals == 3  # none due: the pose found is held
    held = loop.goal
    loop.step(Q_CLEAR, REST, 1.001)
    assert loop.goal is held
    loop.step(Q_CLEAR, REST, 1.002)  # the first step at or after 1.0015 s
    assert loop.goal is first and loop.has_user_goal and loop.pending_goals == 2
    assert loop.filtered_goal is first  # and the tick pulled to it (the filter off)
    loop.step(Q_CLEAR, REST, 1.003)  # exactly at its time
    assert loop.goal is second and loop.pending_goals == 1
    loop.step(Q_CLEAR, REST, 1.007)  # past its time: the next step
    assert loop.goal is third and loop.pending_goals == 0


def test_several_due_goals_the_latest_wins_and_same_times_keep_arrival_order(controller):
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 1.0)
    goals = [offset_goal(controller, Q_CLEAR, [0.001 * i, 0.0, 0.0]) for i in range(1, 6)]
    loop.schedule_goal(goals[0], 1.002)
    loop.schedule_goal(goals[1], 1.004)
    loop.schedule_goal(goals[2], 1.004)  # same time, arrived later: this one
    loop.schedule_goal(goals[3], 1.0041)
    loop.schedule_goal(goals[4], 0.5)  # already passed: due at the next step, before the others
    loop.step(Q_CLEAR, REST, 1.001)
    assert loop.goal is goals[4] and loop.pending_goals == 4
    loop.step(Q_CLEAR, REST, 1.004)  # goals[0], goals[1], goals[2] due: the last by time, then arrival
    assert loop.goal is goals[2] and loop.pending_goals == 1
    loop.step(Q_CLEAR, REST, 1.005)
    assert loop.goal is goals[3] and loop.pending_goals == 0


def test_a_goal_scheduled_before_the_first_state_is_the_first_goal(controller):
    loop = ControlLoop(controller)
    goal = offset_goal(controller, Q_CLEAR, [0.0, 0.02, 0.0])
    loop.schedule_goal(goal, 0.0)
    step = loop.step(Q_CLEAR, REST, 0.0)
    assert step.activated and loop.goal is goal and loop.has_user_goal and loop.filtered_goal is goal


def test_deactivate_drops_pending_goals_and_bad_goal_times_are_refused(controller):
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 1.0)
    loop.schedule_goal(offset_goal(controller, Q_CLEAR, [0.01, 0.0, 0.0]), 1.5)
    loop.deactivate()
    assert loop.pending_goals == 0
    loop.step(Q_OTHER, REST, 1.6)
    assert not loop.has_user_goal
    for bad in (float("nan"), float("inf")):
        with pytest.raises(InputError, match=rf"^goal time must be finite, got {bad!r}$"):
            loop.schedule_goal(Pose(np.zeros(3), np.eye(3)), bad)
    assert loop.pending_goals == 0


# -- a re-configured controller swapped in -----------------------------------------------------------
def test_replace_controller_keeps_the_loop_running_with_the_new_gains(controller):
    loop = ControlLoop(controller)
    goal = offset_goal(controller, Q_CLEAR, [0.0, 0.0, 0.02])
    loop.set_goal(goal)
    loop.step(Q_CLEAR, REST, 1.0)
    loop.step(Q_CLEAR, REST, 1.001)
    softer = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        "compensate_gravity": False, "compensate_coriolis": False, "stiffness_ramp_s": 0.0,
        "goal_filter_time_constant_s": 0.0, "stiffness.translational_n_per_m": [500.0],
        "torque_rate_limit_nm_per_s": 0.0}, urdf_path=IIWA_URDF)
    loop.replace_controller(softer)
    assert loop.controller is softer
    step = loop.step(Q_CLEAR, REST, 1.002)
    assert not step.activated and loop.goal is goal
    np.testing.assert_allclose(step.tick.motion_torque_nm, softer.compute(Q_CLEAR, REST, goal).motion_torque_nm,
                               rtol=1e-9, atol=1e-12)


def test_replace_controller_refuses_another_number_of_joints(controller):
    class SixJoints:
        n_joints = 6

    loop = ControlLoop(controller)
    with pytest.raises(InputError, match=r"^replacement controller has 6 joints, the loop runs 7$"):
        loop.replace_controller(SixJoints())
    assert loop.controller is controller
