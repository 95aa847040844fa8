"""The gains of the wall fields' damping and of the approach braking (control/field_damping.py)
at their edges: none for a point that cannot move along the push (mobility 1/m = 0, or
below the threshold), the closed forms otherwise, and a damping coefficient of exactly
1 N s/m applied like any other."""
import numpy as np
import pytest

from energy_aware_controller.control.field_damping import (approach_braking_gain, wall_damping_coefficient,
                                                           wall_damping_torque_nm)

pytestmark = pytest.mark.core


@pytest.mark.parametrize("mobility", [0.0, 1e-13])
def test_a_point_that_cannot_move_along_the_push_gets_no_gain(mobility):
    assert approach_braking_gain(mobility, 0.02) == 0.0
    assert wall_damping_coefficient(mobility, 300.0, 0.5) == 0.0


def test_the_gains_closed_forms():
    assert approach_braking_gain(0.5, 0.02) == pytest.approx(1.0 / (0.5 * 0.02), rel=1e-15)      # m / τ
    assert wall_damping_coefficient(0.25, 100.0, 0.5) == pytest.approx(2.0 * 0.5 * np.sqrt(100.0 / 0.25),
                                                                       rel=1e-15)                 # 2 ζ √(k m)


def test_a_damping_coefficient_of_one_is_applied():
    """2 ζ √(k m) = 1 N s/m (ζ = 0.5, k = 1 N/m, m = 1 kg): τ = −(row·q̇) row."""
    jacobian = np.eye(3)
    normal = np.array([1.0, 0.0, 0.0])                   # row = nᵀ J_v = (1, 0, 0)
    dq = np.array([0.3, 0.2, -0.1])
    assert wall_damping_coefficient(1.0, 1.0, 0.5) == 1.0
    np.testing.assert_array_equal(wall_damping_torque_nm(jacobian, normal, 1.0, np.eye(3), dq, 0.5),
                                  [-0.3, 0.0, 0.0])
