"""The controller's joints out of a JointState (control/node_policies/joint_state_input.py), without ROS."""
import numpy as np
import pytest

from energy_aware_controller.control.node_policies.joint_state_input import JointStateInput
from energy_aware_controller.control.node_policies.refused_input import RefusedInput

pytestmark = pytest.mark.core

JOINTS = ("A1", "A2", "A3")


def refusal(names, position=None, velocity=None) -> RefusedInput:
    n = len(names)
    position = np.arange(n, dtype=float) if position is None else position
    velocity = np.zeros(n) if velocity is None else velocity
    with pytest.raises(RefusedInput) as caught:
        JointStateInput(JOINTS).select(tuple(names), position, velocity)
    return caught.value


def test_the_joints_are_picked_by_name_from_any_order_and_among_others():
    q, dq = JointStateInput(JOINTS).select(("X", "A3", "A1", "A2"), np.array([9.0, 3.0, 1.0, 2.0]),
                                           np.array([-9.0, -3.0, -1.0, -2.0]))
    assert q.tolist() == [1.0, 2.0, 3.0]
    assert dq.tolist() == [-1.0, -2.0, -3.0]


def test_a_duplicate_name_is_refused_naming_it():
    exc = refusal(("A1", "A2", "A1", "A3"))
    assert exc.key == "state-duplicates"
    assert str(exc) == "joint_states refused: duplicate joint names ['A1']"


def test_a_missing_joint_is_refused_naming_it_and_what_came():
    exc = refusal(("A1", "A3"))
    assert exc.key == "state-missing"
    assert str(exc) == "joint_states refused: missing joints ['A2'] (got ['A1', 'A3'])"


@pytest.mark.parametrize("n_positions, n_velocities", [(3, 2), (2, 3), (3, 0), (4, 3)])
def test_position_and_velocity_lists_of_another_length_than_the_names_are_refused(n_positions, n_velocities):
    exc = refusal(JOINTS, np.zeros(n_positions), np.zeros(n_velocities))
    assert exc.key == "state-lengths"
    assert str(exc) == (f"joint_states refused: 3 names but {n_positions} positions and {n_velocities} "
                        "velocities (velocities are required)")


def test_the_index_is_found_once_per_name_order_and_reused():
    source = JointStateInput(JOINTS)
    names = ("A2", "A1", "A3")
    index = source.index(names)
    assert index.tolist() == [1, 0, 2]
    assert source.index(names) is index
    assert source.index(tuple(list(names))) is index  # an equal name list of another message
    other = source.index(JOINTS)
    assert other is not index and other.tolist() == [0, 1, 2]


def test_a_refused_name_list_is_not_cached():
    source = JointStateInput(JOINTS)
    for _ in range(2):
        with pytest.raises(RefusedInput):
            source.index(("A1", "A1", "A2", "A3"))
