"""The controller's checks of a goal_pose (control/node_policies/goal_input.py), without ROS."""
import numpy as np
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.control.node_policies.goal_input import MAX_PENDING_GOALS, checked_goal, submit_goal
from energy_aware_controller.control.node_policies.refused_input import RefusedInput
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

POSITION_M = [0.4, 0.1, 0.5]
UNIT_XYZW = [0.0, 1.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def controller():
    return EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)


@pytest.fixture
def loop(controller):
    return ControlLoop(controller)


@pytest.mark.parametrize("frame_id", ["", "link_0", "/link_0"])
def test_a_goal_in_the_base_frame_or_without_a_frame_is_taken(frame_id):
    goal, warning = checked_goal(frame_id, "link_0", POSITION_M, UNIT_XYZW)
    assert goal.position_m.tolist() == POSITION_M
    assert warning == ""


@pytest.mark.parametrize("frame_id", ["world", "/world", "link_00"])
def test_a_goal_in_another_frame_is_refused_naming_both_frames(frame_id):
    with pytest.raises(RefusedInput) as caught:
        checked_goal(frame_id, "link_0", POSITION_M, UNIT_XYZW)
    assert caught.value.key == "goal-frame"
    assert str(caught.value) == (f"goal_pose refused: frame_id {frame_id!r} is not the base frame 'link_0' "
                                 "(no tf lookup here: transform it before publishing)")


@pytest.mark.parametrize("position, quaternion", [([np.nan, 0.0, 0.5], UNIT_XYZW),
                                                  (POSITION_M, [0.0, 0.0, 0.0, 0.0]),
                                                  (POSITION_M, [0.0, np.inf, 0.0, 1.0])])
def test_an_invalid_pose_is_refused(position, quaternion):
    with pytest.raises(RefusedInput) as caught:
        checked_goal("", "link_0", position, quaternion)
    assert caught.value.key.startswith("goal-input:")
    assert str(caught.value).startswith("goal_pose refused: ")


def test_a_quaternion_off_unit_norm_is_normalised_with_a_warning():
    goal, warning = checked_goal("", "link_0", POSITION_M, [0.0, 2.0, 0.0, 0.0])
    assert warning == "goal_pose quaternion has norm 2: normalised"
    same, _ = checked_goal("", "link_0", POSITION_M, [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(goal.rotation, same.rotation)
    assert checked_goal("", "link_0", POSITION_M, [0.0, 1.0005, 0.0, 0.0])[1] == ""  # within 1e-3


def test_an_unstamped_goal_acts_at_once_and_a_stamped_one_is_scheduled(loop):
    goal, _ = checked_goal("", "link_0", POSITION_M, UNIT_XYZW)
    assert submit_goal(loop, goal, 0, 0) == "goal received: [0.4, 0.1, 0.5] m"
    assert loop.has_user_goal and loop.goal is goal and loop.pending_goals == 0
    assert submit_goal(loop, goal, 12, 500_000_000) == ""  # only the first goal is logged
    assert loop.pending_goals == 1


def test_the_first_goal_line_comes_also_for_a_scheduled_first_goal(loop):
    goal, _ = checked_goal("", "link_0", POSITION_M, UNIT_XYZW)
    assert submit_goal(loop, goal, 1, 0) == "goal received: [0.4, 0.1, 0.5] m"
    assert not loop.has_user_goal and loop.pending_goals == 1
    assert submit_goal(loop, goal, 2, 0) == ""


def test_stamped_goals_beyond_the_queue_limit_are_refused_unstamped_ones_not(loop):
    goal, _ = checked_goal("", "link_0", POSITION_M, UNIT_XYZW)
    for i in range(3):
        submit_goal(loop, goal, 10 + i, 0, max_pending=3)
    with pytest.raises(RefusedInput) as caught:
        submit_goal(loop, goal, 20, 0, max_pending=3)
    assert caught.value.key == "goal-queue"
    assert str(caught.value) == ("goal_pose refused: 3 goals already wait for their stamps (a publisher "
                                 "stamping goals far in the future?)")
    assert loop.pending_goals == 3
    submit_goal(loop, goal, 0, 0, max_pending=3)
    assert loop.has_user_goal
    assert MAX_PENDING_GOALS == 10000
