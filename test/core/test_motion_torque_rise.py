"""The motion torque's rise limit after a new goal (``motion_torque_rise_nm_per_s``,
``motion_torque_rise_free_nm``): the λ-scaled spring torque's largest joint entry grows
beyond the free size by at most the rate times the step's period, keeps its direction,
falls at once, and is released once the goal's torque is reached (a push or a release is
answered at once); 0 is the paper's torque at once."""
import numpy as np
import pytest

from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_CONFIG, IIWA_URDF, power_capped_state

pytestmark = pytest.mark.core

Q_CLEAR = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])  # clear of every wall and limit
REST = np.zeros(7)
RATE_NM_PER_S = 20.0
FREE_NM = 1.0
# the rest of the law's additions off, so that only the rise limit shapes the motion torque
ONLY_THE_RISE_LIMIT = {"stiffness_ramp_s": 0.0, "goal_filter_time_constant_s": 0.0, "scale_rise_per_s": 0.0,
                       "power_cap_rate_per_s": 0.0, "compensate_gravity": False, "compensate_coriolis": False,
                       "walls.names": [], "points.names": [], "joint_limits.enabled": False}


def controller_with(rate_nm_per_s):
    return EnergyAwareController.from_parameters({**ONLY_THE_RISE_LIMIT,
                                                  "motion_torque_rise_nm_per_s": rate_nm_per_s}, urdf_path=IIWA_URDF)


def far_goal(controller):
    """A goal step whose spring energy is beyond E_max: λ < 1 at once, a pull of several N m."""
    ee = controller.ee_pose(Q_CLEAR)
    return Pose(ee.position_m + np.array([0.15, 0.1, -0.1]), ee.rotation)


def loop_after_a_far_goal():
    """A loop active at Q_CLEAR since t = 1 s with :func:`far_goal` just set."""
    controller = controller_with(RATE_NM_PER_S)
    goal = far_goal(controller)
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 1.0)
    loop.set_goal(goal)
    return controller, goal, loop


def test_a_goal_step_raises_the_motion_torque_at_the_rate_keeping_its_direction():
    controller = controller_with(RATE_NM_PER_S)
    goal = far_goal(controller)
    free = controller.compute(Q_CLEAR, REST, goal)  # no last tick: the torque at once
    assert free.lam < 1.0 and np.abs(free.motion_torque_nm).max() > 2.0
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 1.0)
    loop.set_goal(goal)
    peaks = []
    for tick in range(1, 400):
        step = loop.step(Q_CLEAR, REST, 1.0 + 0.001 * tick)
        motion = step.tick.motion_torque_nm
        peaks.append(np.abs(motion).max())
        # along the unlimited torque, never longer than it
        np.testing.assert_allclose(motion, step.tick.motion_rise_scale * free.motion_torque_nm, rtol=1e-9,
                                   atol=1e-12)
        assert step.tick.lam == pytest.approx(free.lam, rel=1e-12)  # the energy factor is eq. (12)'s
    assert peaks[0] == pytest.approx(FREE_NM)  # up to the free size at once
    growth = np.diff(peaks)
    assert growth.max() <= RATE_NM_PER_S * 0.001 + 1e-12
    assert growth[0] == pytest.approx(RATE_NM_PER_S * 0.001)  # then at the rate
    full = np.abs(free.motion_torque_nm).max()
    reach = int((full - FREE_NM) / (RATE_NM_PER_S * 0.001)) + 2
    assert peaks[reach] == pytest.approx(full, rel=1e-9)
    assert not loop.ramping_motion  # reached: released


def test_the_rise_is_the_rate_times_the_steps_own_period():
    controller, goal, loop = loop_after_a_far_goal()
    first = loop.step(Q_CLEAR, REST, 1.001)
    later = loop.step(Q_CLEAR, REST, 1.005)  # a 4 ms step
    assert np.abs(later.tick.motion_torque_nm).max() - np.abs(first.tick.motion_torque_nm).max() == \
        pytest.approx(RATE_NM_PER_S * 0.004)


def test_small_torques_are_not_limited():
    controller = controller_with(RATE_NM_PER_S)
    ee = controller.ee_pose(Q_CLEAR)
    near = Pose(ee.position_m + np.array([0.002, 0.0, 0.0]), ee.rotation)
    unlimited = controller.compute(Q_CLEAR, REST, near).motion_torque_nm
    assert 0.1 < np.abs(unlimited).max() < FREE_NM
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 1.0)
    loop.set_goal(near)
    step = loop.step(Q_CLEAR, REST, 1.001)
    np.testing.assert_allclose(step.tick.motion_torque_nm, unlimited, rtol=1e-12, atol=1e-12)


def test_a_push_after_the_goal_is_reached_is_answered_at_once():
    """The limit acts on a new goal's torque only: once it is reached, a displaced arm (a
    push, a release) gets the spring's full torque on that very tick; a rise limit there
    would lag the spring's own loop (a wobble after every push)."""
    controller = controller_with(RATE_NM_PER_S)
    ee = controller.ee_pose(Q_CLEAR)
    goal = Pose(ee.position_m + np.array([0.02, 0.0, 0.0]), ee.rotation)
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 1.0)
    loop.set_goal(goal)
    for tick in range(1, 1000):
        loop.step(Q_CLEAR, REST, 1.0 + 0.001 * tick)
    assert not loop.ramping_motion
    pushed = Q_CLEAR + np.array([0.0, 0.15, 0.0, 0.1, 0.0, 0.0, 0.0])
    step = loop.step(pushed, REST, 2.0)
    unlimited = controller.compute(pushed, REST, goal).motion_torque_nm
    assert np.abs(unlimited).max() > np.abs(loop.step(Q_CLEAR, REST, 2.001).tick.motion_torque_nm).max() + 5.0
    np.testing.assert_allclose(step.tick.motion_torque_nm, unlimited, rtol=1e-12, atol=1e-12)
    assert step.tick.motion_rise_scale == 1.0


def test_the_motion_torque_falls_at_once():
    controller, goal, loop = loop_after_a_far_goal()
    for tick in range(1, 500):
        loop.step(Q_CLEAR, REST, 1.0 + 0.001 * tick)
    ee = controller.ee_pose(Q_CLEAR)
    near = Pose(ee.position_m + np.array([0.001, 0.0, 0.0]), ee.rotation)  # a much smaller pull
    loop.set_goal(near)
    after = loop.step(Q_CLEAR, REST, 1.5)
    np.testing.assert_allclose(after.tick.motion_torque_nm, controller.compute(Q_CLEAR, REST, near).motion_torque_nm,
                               rtol=1e-12, atol=1e-12)
    assert after.tick.motion_rise_scale == 1.0


def test_zero_is_the_papers_torque_at_once():
    controller = controller_with(0.0)
    goal = far_goal(controller)
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 1.0)
    loop.set_goal(goal)
    step = loop.step(Q_CLEAR, REST, 1.001)
    np.testing.assert_allclose(step.tick.motion_torque_nm, controller.compute(Q_CLEAR, REST, goal).motion_torque_nm,
                               rtol=1e-12, atol=1e-12)


def test_only_the_spring_is_held_back():
    """Behind C1 with a far goal: the walls' push, the damping and the model terms are what
    the law without the rise limit commands, on the limited tick itself."""
    q_behind_c1 = np.array([0.2, 0.6, -0.1, -1.5, 0.2, 0.9, 0.1])  # links 6, 7, flange behind C1
    dq = np.array([0.1, -0.2, 0.1, 0.3, -0.2, 0.1, 0.2])
    overrides = {"stiffness_ramp_s": 0.0, "goal_filter_time_constant_s": 0.0, "torque_rate_limit_nm_per_s": 0.0}
    limited = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        **overrides, "motion_torque_rise_nm_per_s": RATE_NM_PER_S, "motion_torque_rise_free_nm": 0.0},
        urdf_path=IIWA_URDF)
    free = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**overrides, "motion_torque_rise_nm_per_s": 0.0},
                                           urdf_path=IIWA_URDF)
    goal = far_goal(limited)
    last = np.array([1.0, 1.0, 1.0, 0.0])  # the last tick commanded no motion torque
    held = limited.compute_checked(q_behind_c1, dq, goal, 1.0, 0.001, last_scales=last)
    at_once = free.compute_checked(q_behind_c1, dq, goal, 1.0, 0.001, last_scales=last)
    assert held.wall_contacts and np.abs(held.wall_torque_nm).max() > 1.0
    assert held.motion_rise_scale < 0.1
    np.testing.assert_allclose(held.motion_torque_nm, held.motion_rise_scale * at_once.motion_torque_nm
                               * held.motion_scale / at_once.motion_scale, rtol=1e-9, atol=1e-12)
    for name in ("wall_torque_nm", "joint_limit_torque_nm", "field_damping_torque_nm", "coriolis_torque_nm",
                 "gravity_torque_nm"):
        np.testing.assert_allclose(getattr(held, name), getattr(at_once, name), rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(held.torque_unsaturated_nm - held.motion_torque_nm + held.damping_torque_nm,
                               at_once.torque_unsaturated_nm - at_once.motion_torque_nm + at_once.damping_torque_nm,
                               rtol=1e-12, atol=1e-9)


def test_the_ramp_starts_from_the_torque_before_the_power_caps_scale():
    """Beyond P_max with β at its stability cap the power cap scales the applied motion
    torque down (s < 1); the next tick's rise starts from the torque before that scale, so
    the ramp goes on at its rate (compounded with s, the two would hold the torque near
    zero while the power is capped)."""
    controller = EnergyAwareController.from_parameters({
        "walls.names": [], "points.names": [], "joint_limits.enabled": False, "power_cap_rate_per_s": 0.0,
        "motion_torque_rise_nm_per_s": RATE_NM_PER_S}, urdf_path=IIWA_URDF)
    q, dq, goal = power_capped_state(controller)
    free = controller.compute_checked(q, dq, goal, 1.0)
    assert free.motion_scale < 0.9
    last_peak = 0.5 * np.abs(free.motion_torque_nm).max() / free.motion_scale  # the ramp binds
    tick = controller.compute_checked(q, dq, goal, 1.0, 0.001, last_scales=np.array([1.0, 1.0, 1.0, last_peak]))
    assert tick.motion_rise_scale < 1.0 and tick.motion_scale < 0.9
    assert tick.motion_peak_nm == pytest.approx(last_peak + RATE_NM_PER_S * 0.001, rel=1e-12)
    assert np.abs(tick.motion_torque_nm).max() == pytest.approx(tick.motion_scale * tick.motion_peak_nm, rel=1e-12)
