"""The motion torque's rise limit (``motion_torque_rise_nm_per_s``,
``motion_torque_rise_free_nm``) away from the values the main tests use: a rate below
1 N m/s still limits, a free size below 1 N m bounds the first step of a new goal's
torque and leaves a smaller torque alone, the reported peak is the torque's own for a
torque below 1 N m, and a step of unknown period rises over the configured period."""
import numpy as np
import pytest

from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_URDF
from test_motion_torque_rise import ONLY_THE_RISE_LIMIT, Q_CLEAR, REST, far_goal

pytestmark = pytest.mark.core


def controller_with(rate_nm_per_s, free_nm):
    return EnergyAwareController.from_parameters({**ONLY_THE_RISE_LIMIT, "motion_torque_rise_nm_per_s": rate_nm_per_s,
                                                  "motion_torque_rise_free_nm": free_nm}, urdf_path=IIWA_URDF)


def first_steps_after(controller, goal, steps):
    loop = ControlLoop(controller)
    loop.step(Q_CLEAR, REST, 1.0)
    loop.set_goal(goal)
    return [loop.step(Q_CLEAR, REST, 1.0 + 0.001 * k).tick for k in range(1, steps + 1)]


def near_goal_and_its_torque(controller, dx_m: float):
    """A goal ``dx_m`` along x from the flange at Q_CLEAR, and the unlimited motion torque there."""
    ee = controller.ee_pose(Q_CLEAR)
    goal = Pose(ee.position_m + np.array([dx_m, 0.0, 0.0]), ee.rotation)
    return goal, controller.compute(Q_CLEAR, REST, goal).motion_torque_nm


def test_a_rate_below_one_nm_per_s_still_limits():
    controller = controller_with(0.5, 1.0)
    goal = far_goal(controller)
    assert np.abs(controller.compute(Q_CLEAR, REST, goal).motion_torque_nm).max() > 2.0
    peaks = [np.abs(t.motion_torque_nm).max() for t in first_steps_after(controller, goal, 3)]
    np.testing.assert_allclose(peaks, [1.0, 1.0005, 1.001], rtol=1e-12)


def test_a_free_size_below_one_nm_bounds_the_first_step():
    controller = controller_with(20.0, 0.2)
    goal, full = near_goal_and_its_torque(controller, 0.0025)
    assert 0.3 < np.abs(full).max() < 1.0
    first, second = first_steps_after(controller, goal, 2)
    np.testing.assert_allclose(first.motion_torque_nm, full * 0.2 / np.abs(full).max(), rtol=1e-12)
    assert np.abs(second.motion_torque_nm).max() == pytest.approx(0.22, rel=1e-12)


def test_a_torque_below_the_free_size_is_not_limited_and_is_the_reported_peak():
    controller = controller_with(20.0, 0.2)
    goal, full = near_goal_and_its_torque(controller, 0.0005)
    assert 0.01 < np.abs(full).max() < 0.2
    (tick,) = first_steps_after(controller, goal, 1)
    np.testing.assert_allclose(tick.motion_torque_nm, full, rtol=1e-12, atol=1e-15)
    assert tick.motion_rise_scale == 1.0
    assert tick.motion_peak_nm == pytest.approx(np.abs(full).max(), rel=1e-12)


def test_a_step_of_unknown_period_rises_over_the_configured_period():
    controller = controller_with(20.0, 1.0)
    goal = far_goal(controller)
    last = np.array([1.0, 1.0, 1.0, 2.0])  # the last tick's motion torque peaked at 2 N m
    tick = controller.compute_checked(Q_CLEAR, REST, goal, 1.0, None, last_scales=last)
    assert tick.motion_rise_scale < 1.0
    assert tick.motion_peak_nm == pytest.approx(2.0 + 20.0 * controller.config.loop_period_s, rel=1e-12)
