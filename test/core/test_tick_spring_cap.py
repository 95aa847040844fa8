"""The stability caps' one scale for the whole spring (core/loop_stability.py, cap 3),
through the public tick: a spring within its stiffness budget is left alone, a stiffer
one is scaled by a single factor below 1."""
import numpy as np
import pytest

from energy_aware_controller.core import EnergyAwareController
from energy_aware_controller.core.pose import Pose
from helpers import IIWA_CONFIG

pytestmark = pytest.mark.core

Q = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])


def _pair(translational_n_per_m):
    stiffness = {"stiffness.translational_n_per_m": [translational_n_per_m],
                 "stiffness.rotational_nm_per_rad": [translational_n_per_m / 20.0]}
    return (EnergyAwareController.from_yaml(IIWA_CONFIG, overrides=stiffness),
            EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**stiffness, "stability_caps": False}))


def _motion(controller):
    ee = controller.ee_pose(Q)
    goal = Pose(ee.position_m + np.array([0.005, 0.003, 0.0]), ee.rotation)  # U ≪ E_max: λ = 1
    tick = controller.compute(Q, np.zeros(7), goal)
    assert tick.lam == 1.0
    return tick.motion_torque_nm


def test_a_spring_within_its_budget_is_not_scaled():
    capped, paper = _pair(200.0)
    np.testing.assert_allclose(_motion(capped), _motion(paper), rtol=1e-12, atol=1e-15)


def test_a_stiffer_spring_is_scaled_by_one_factor_below_one():
    capped, paper = _pair(2000.0)
    a, b = _motion(capped), _motion(paper)
    pulled = np.abs(b) > 1e-6
    ratio = a[pulled] / b[pulled]
    assert 0.0 < ratio[0] < 1.0
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)
