"""What the controller node publishes on ~/constraints (control/node_policies/constraint_values.py), without ROS."""
from types import SimpleNamespace

import numpy as np
import pytest

from energy_aware_controller.control.node_policies.constraint_values import constraint_labels, constraint_values

pytestmark = pytest.mark.core

CONTROLLER = SimpleNamespace(points=[SimpleNamespace(name="tip"), SimpleNamespace(name="elbow")],
                             joint_names=("A1", "A2"))


def tick(contacts=()):
    return SimpleNamespace(point_distances_m=np.array([0.3, 0.05]), joint_limit_torque_nm=np.array([0.0, 1.5]),
                           wall_torque_nm=np.array([-2.0, 0.5]),
                           wall_contacts=tuple(SimpleNamespace(point=p, sigma=s) for p, s in contacts))


def test_labels_name_each_value_in_order():
    assert constraint_labels(CONTROLLER) == ("distance:tip", "distance:elbow", "sigma:tip", "sigma:elbow",
                                             "tau_jla:A1", "tau_jla:A2", "tau_cc:A1", "tau_cc:A2")
    assert constraint_values(CONTROLLER, tick()).tolist() == [0.3, 0.05, 0.0, 0.0, 0.0, 1.5, -2.0, 0.5]


def test_sigma_is_summed_over_the_walls_acting_on_a_point():
    values = constraint_values(CONTROLLER, tick([("elbow", 0.25), ("elbow", 0.5), ("tip", 1.0)]))
    assert values[2:4].tolist() == [1.0, 0.75]
