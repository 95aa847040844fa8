"""The ControlLoop around the pure tick: goal holding, stiffness ramp, activation and
time bookkeeping, and torque shaping in the documented order
sum → rate limit (rate · dt per tick) → per-joint saturation."""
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
DT_S = 0.001


@pytest.fixture(scope="module")
def controller():
    return EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)


@pytest.fixture(scope="module")
def bare_controller():
    """No gravity, Coriolis or ramp: at rest away from walls and limits the sum is τ_Motion.
    The stability caps off: at a 4 ms period they scale the spring down (control/loop_stability.py),
    and these tests are about the loop's shaping of whatever the law commands."""
    return EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        "compensate_gravity": False, "compensate_coriolis": False, "stiffness_ramp_s": 0.0,
        "stability_caps": False, "goal_filter_time_constant_s": 0.0, "motion_torque_rise_nm_per_s": 0.0},
        urdf_path=IIWA_URDF)


def shaped(bare_controller, rate_nm_per_s, limit_nm, **changes):
    """The bare controller with another rate limit and per-joint torque limits (same model)."""
    config = replace(bare_controller.config, torque_rate_limit_nm_per_s=rate_nm_per_s,
                     torque_limits_nm=(limit_nm,) * 7, **changes)
    return EnergyAwareController(config, bare_controller.robot)


def offset_goal(controller, q, offset_m):
    ee = controller.ee_pose(q)
    return Pose(ee.position_m + np.asarray(offset_m, dtype=float), ee.rotation)


# -- goal holding and the stiffness ramp ----------------------------------------------------------
def test_activation_holds_the_current_pose_without_a_jump(controller):
    loop = ControlLoop(controller)
    step = loop.step(Q_CLEAR, REST, 10.0)
    assert step.activated and loop.active and not loop.has_user_goal
    ee = controller.ee_pose(Q_CLEAR)
    np.testing.assert_allclose(loop.goal.position_m, ee.position_m, atol=1e-12)
    np.testing.assert_allclose(loop.goal.rotation, ee.rotation, atol=1e-12)
    # the holding torque (gravity), not limited by the rate limit although it is far from 0
    holding = step.tick.gravity_torque_nm
    assert np.abs(holding).max() > 10.0
    np.testing.assert_allclose(step.torque_nm, holding, atol=1e-9)
    assert not step.rate_limited_joints.any()
    # later steps at the same pose keep holding it: nothing moves the command
    later = loop.step(Q_CLEAR, REST, 10.0 + DT_S)
    assert not later.activated
    np.testing.assert_allclose(later.torque_nm, holding, atol=1e-9)


def test_stiffness_ramps_in_linearly():
    # the stability caps off: they bound the spring's absolute stiffness, so with them the
    # ramp is linear only up to where the cap binds
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"stability_caps": False}, urdf_path=IIWA_URDF)
    ramp_s = controller.config.stiffness_ramp_s
    assert ramp_s == 0.5
    loop = ControlLoop(controller)
    goal = offset_goal(controller, Q_CLEAR, [0.01, 0.0, 0.0])  # U = 0.1 J ≪ E_max: λ = 1
    loop.set_goal(goal)
    t0 = 3.0
    first = loop.step(Q_CLEAR, REST, t0)
    assert first.tick.stiffness_scale == 0.0 and not first.tick.motion_torque_nm.any()
    full = controller.compute(Q_CLEAR, REST, goal).motion_torque_nm
    for fraction in (0.1, 0.5, 0.9):
        step = loop.step(Q_CLEAR, REST, t0 + fraction * ramp_s)
        assert step.tick.stiffness_scale == pytest.approx(fraction)
        assert step.tick.lam == 1.0
        np.testing.assert_allclose(step.tick.motion_torque_nm, fraction * full, rtol=1e-9, atol=1e-12)
    after = loop.step(Q_CLEAR, REST, t0 + 2.0 * ramp_s)
    assert after.tick.stiffness_scale == 1.0
    np.testing.assert_allclose(after.tick.motion_torque_nm, full, rtol=1e-12)


def test_goal_set_before_the_first_state_is_kept(controller):
    loop = ControlLoop(controller)
    goal = offset_goal(controller, Q_CLEAR, [0.0, 0.05, -0.02])
    loop.set_goal(goal)
    assert loop.goal is goal and not loop.active
    step = loop.step(Q_CLEAR, REST, 0.0)
    assert step.activated and loop.goal is goal and loop.has_user_goal


def test_deactivate_drops_the_goal_and_reactivation_holds_the_new_pose(controller):
    loop = ControlLoop(controller)
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.0, 0.05, 0.0]))
    loop.step(Q_CLEAR, REST, 0.0)
    loop.step(Q_CLEAR, REST, 0.6)
    loop.deactivate()
    assert not loop.active and not loop.has_user_goal
    step = loop.step(Q_OTHER, REST, 0.601)
    assert step.activated and step.tick.stiffness_scale == 0.0
    np.testing.assert_allclose(loop.goal.position_m, controller.ee_pose(Q_OTHER).position_m, atol=1e-12)
    np.testing.assert_allclose(step.torque_nm, step.tick.gravity_torque_nm, atol=1e-9)


# -- time ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("repeat_s", [1.0, 0.9999, 0.6])
def test_time_that_does_not_advance_is_refused(controller, repeat_s):
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 0.9)
    before = loop.step(Q_CLEAR, REST, 1.0).torque_nm
    with pytest.raises(InputError, match=f"{repeat_s:.6f}"):
        loop.step(Q_CLEAR, REST, repeat_s)
    # refused steps change nothing: the next good step continues from the last command
    step = loop.step(Q_CLEAR, REST, 1.001)
    assert not step.activated and loop.active
    np.testing.assert_allclose(step.torque_nm, before, atol=1e-9)


@pytest.mark.parametrize("bad_time", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_time_is_refused_naming_it(controller, bad_time):
    loop = ControlLoop(controller)
    with pytest.raises(InputError, match=repr(bad_time)):
        loop.step(Q_CLEAR, REST, bad_time)


def test_large_backwards_jump_reactivates(controller):
    loop = ControlLoop(controller)
    loop.set_goal(offset_goal(controller, Q_CLEAR, [0.0, 0.05, 0.0]))
    loop.step(Q_CLEAR, REST, 5.0)
    loop.step(Q_CLEAR, REST, 5.001)
    assert loop.restart_jump_s == 0.5
    step = loop.step(Q_OTHER, REST, 5.001 - 0.6)  # the simulator restarted
    assert step.activated and not loop.has_user_goal and step.tick.stiffness_scale == 0.0
    np.testing.assert_allclose(loop.goal.position_m, controller.ee_pose(Q_OTHER).position_m, atol=1e-12)
    # and not rate-limited from the old command: the new holding torque at once
    np.testing.assert_allclose(step.torque_nm, step.tick.gravity_torque_nm, atol=1e-9)
    assert not loop.step(Q_OTHER, REST, 5.001 - 0.599).activated


# -- torque shaping: sum → rate limit → saturation --------------------------------------------------
def test_sum_passes_unchanged_when_no_limit_binds(bare_controller):
    loop = ControlLoop(bare_controller)
    assert loop.step(Q_CLEAR, REST, 0.0).torque_nm == pytest.approx(np.zeros(7), abs=1e-9)
    loop.set_goal(offset_goal(bare_controller, Q_CLEAR, [0.0002, 0.0, 0.0]))  # a tiny spring: |τ| < 1 N m
    step = loop.step(Q_CLEAR, REST, DT_S)
    assert 0.01 < np.abs(step.tick.torque_unsaturated_nm).max() < 1.0
    np.testing.assert_array_equal(step.torque_nm, step.tick.torque_unsaturated_nm)
    assert not step.rate_limited_joints.any() and not step.saturated_joints.any()


@pytest.mark.parametrize("dt_s", [0.001, 0.004])
def test_rate_limit_per_tick_is_rate_times_dt(bare_controller, dt_s):
    rate = bare_controller.config.torque_rate_limit_nm_per_s
    assert rate == 1000.0  # the default: 1 N m per ms
    loop = ControlLoop(bare_controller)
    loop.step(Q_CLEAR, REST, 0.0)
    loop.set_goal(offset_goal(bare_controller, Q_CLEAR, [0.0, 0.05, 0.03]))
    last = np.zeros(7)
    ticks_limited = 0
    for k in range(1, 40):
        step = loop.step(Q_CLEAR, REST, k * dt_s)
        ticks_limited += bool(step.rate_limited_joints.any())
        total = step.tick.torque_unsaturated_nm
        expected = last + np.clip(total - last, -rate * dt_s, rate * dt_s)
        np.testing.assert_allclose(step.torque_nm, expected, atol=1e-9)
        np.testing.assert_array_equal(step.rate_limited_joints, np.abs(total - last) > rate * dt_s)
        last = step.torque_nm
    assert np.abs(step.tick.torque_unsaturated_nm).max() > 10.0
    assert ticks_limited >= 5  # the limit did bind, for several ticks


def test_saturation_alone_clips_the_sum(bare_controller):
    limit = 3.0
    loop = ControlLoop(shaped(bare_controller, 0.0, limit))  # rate limit off
    loop.step(Q_CLEAR, REST, 0.0)
    loop.set_goal(offset_goal(bare_controller, Q_CLEAR, [0.0, 0.05, 0.03]))
    step = loop.step(Q_CLEAR, REST, DT_S)
    total = step.tick.torque_unsaturated_nm
    assert np.abs(total).max() > 3 * limit
    np.testing.assert_allclose(step.torque_nm, np.clip(total, -limit, limit))
    np.testing.assert_array_equal(step.saturated_joints, np.abs(total) > limit)
    assert not step.rate_limited_joints.any()


def test_rate_limit_then_saturation(bare_controller):
    """The rate limit acts on the sum; saturation clips what it lets through, so the command
    climbs by rate · dt per tick and then stays at the torque limit — never beyond it."""
    limit, rate = 2.5, 1000.0
    loop = ControlLoop(shaped(bare_controller, rate, limit))
    loop.step(Q_CLEAR, REST, 0.0)
    loop.set_goal(offset_goal(bare_controller, Q_CLEAR, [0.0, 0.05, 0.03]))
    last = np.zeros(7)
    both_seen = rate_only_seen = False
    for k in range(1, 8):
        step = loop.step(Q_CLEAR, REST, k * DT_S)
        total = step.tick.torque_unsaturated_nm
        rate_limited = last + np.clip(total - last, -rate * DT_S, rate * DT_S)
        np.testing.assert_allclose(step.torque_nm, np.clip(rate_limited, -limit, limit), atol=1e-9)
        assert np.all(np.abs(step.torque_nm) <= limit)
        np.testing.assert_array_equal(step.saturated_joints, np.abs(rate_limited) > limit)
        both_seen |= bool((step.rate_limited_joints & step.saturated_joints).any())
        rate_only_seen |= bool((step.rate_limited_joints & ~step.saturated_joints).any())
        last = step.torque_nm
    assert both_seen and rate_only_seen
    # ticks 1-2 climb 1 N m each on the strongly pulled joints; from tick 3 they sit at the limit
    strong = np.abs(total) > 3 * limit
    assert strong.any()
    np.testing.assert_allclose(np.abs(step.torque_nm[strong]), limit)


def test_a_saturated_first_command_is_not_rate_limited(bare_controller):
    """At activation the holding torque goes out at once, clipped to the limits."""
    limit = 5.0
    gravity = shaped(bare_controller, 1000.0, limit, compensate_gravity=True)
    step = ControlLoop(gravity).step(Q_CLEAR, REST, 0.0)
    g = step.tick.gravity_torque_nm
    assert np.abs(g).max() > limit + 1.0
    np.testing.assert_allclose(step.torque_nm, np.clip(g, -limit, limit), atol=1e-9)
    assert not step.rate_limited_joints.any()
    np.testing.assert_array_equal(step.saturated_joints, np.abs(g) > limit)
