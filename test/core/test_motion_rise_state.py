"""The control loop's ``ramping_motion`` flag (control/control_loop.py): False (the bool, as
documented) on a new loop and once a goal's motion torque is reached, True from a new
goal until then."""
import numpy as np
import pytest

from energy_aware_controller.control.control_loop import ControlLoop
from test_motion_torque_rise import Q_CLEAR, REST, RATE_NM_PER_S, controller_with, loop_after_a_far_goal

pytestmark = pytest.mark.core


def test_a_new_loop_is_not_ramping():
    loop = ControlLoop(controller_with(RATE_NM_PER_S))
    assert loop.ramping_motion is False
    loop.step(Q_CLEAR, REST, 1.0)
    assert loop.ramping_motion is False


def test_ramping_from_a_new_goal_until_its_torque_is_reached():
    controller, goal, loop = loop_after_a_far_goal()
    assert loop.ramping_motion is True
    full = np.abs(controller.compute(Q_CLEAR, REST, goal).motion_torque_nm).max()
    for tick in range(1, 400):
        step = loop.step(Q_CLEAR, REST, 1.0 + 0.001 * tick)
        if step.tick.motion_rise_scale >= 1.0:
            break
        assert loop.ramping_motion is True
    assert np.abs(step.tick.motion_torque_nm).max() == pytest.approx(full, rel=1e-9)
    assert loop.ramping_motion is False
