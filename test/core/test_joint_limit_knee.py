"""The joint-limit field beyond the stability cap's knee (control/joint_limit_field.py,
``capped_joint_limit_torque_and_stiffness``): where eq. (23)'s slope Ω (3/δ⁴ − 2/(q_J δ³))
exceeds the cap k_c, the torque continues linearly with slope k_c from the distance δ*
at which the slope equals it. Oracle: δ* as the root in (δ, q_J) of the quartic
k_c q_J δ⁴ + 2 Ω δ − 3 Ω q_J = 0 (numpy's polynomial roots), not the kernel's bisection."""
import numpy as np
import pytest

from energy_aware_controller.control.joint_limit_field import capped_joint_limit_torque_and_stiffness

pytestmark = pytest.mark.core

OMEGA, ACTIVATION, SATURATION = 0.025, 0.25, 0.005
LOWER, UPPER = -1.0, 1.0


def field(q, cap, start=0.0):
    table = np.array([[LOWER], [UPPER], [ACTIVATION]])
    torque, stiffness = np.full(1, start), np.full(1, start)
    active = capped_joint_limit_torque_and_stiffness(np.array([q]), table, OMEGA, SATURATION, np.array([cap]),
                                                     torque, stiffness)
    return active, torque[0], stiffness[0]


def knee_torque(distance, cap):
    roots = np.roots([cap * ACTIVATION, 0.0, 0.0, 2.0 * OMEGA, -3.0 * OMEGA * ACTIVATION])
    knee = [r.real for r in roots if abs(r.imag) < 1e-12 and distance < r.real < ACTIVATION]
    assert len(knee) == 1
    knee = knee[0]
    return OMEGA / knee ** 2 * (1.0 / knee - 1.0 / ACTIVATION) + cap * (knee - distance)


@pytest.mark.parametrize("distance", [0.02, 0.06])
@pytest.mark.parametrize("side", [1.0, -1.0])   # near the lower limit (pushes +), the upper (−)
def test_beyond_the_knee_the_torque_continues_with_the_capped_slope(distance, side):
    slope = OMEGA * (3.0 / distance ** 4 - 2.0 / (ACTIVATION * distance ** 3))
    cap = 0.3 * slope
    q = LOWER + distance if side > 0 else UPPER - distance
    active, torque, stiffness = field(q, cap, start=1.0)   # the outputs are added to
    assert active is True
    assert stiffness - 1.0 == pytest.approx(cap, rel=1e-12)
    assert (torque - 1.0) * side == pytest.approx(knee_torque(distance, cap), rel=1e-9)
    # below the knee's slope the paper's field: Ω/δ² (1/δ − 1/q_J), slope Ω (3/δ⁴ − 2/(q_J δ³))
    _, torque, stiffness = field(q, 2.0 * slope)
    assert torque * side == pytest.approx(OMEGA / distance ** 2 * (1.0 / distance - 1.0 / ACTIVATION), rel=1e-12)
    assert stiffness == pytest.approx(slope, rel=1e-12)


@pytest.mark.parametrize("q", [LOWER + ACTIVATION, UPPER - ACTIVATION])
def test_at_the_activation_distance_the_joint_is_in_its_zone(q):
    """δ = q_J exactly: zero torque, slope Ω (3 − 2)/q_J⁴, and the joint counts as in a zone."""
    active, torque, stiffness = field(q, np.inf)
    assert active is True and torque == 0.0
    assert stiffness == pytest.approx(OMEGA / ACTIVATION ** 4, rel=1e-12)


def test_outside_every_zone_nothing_and_not_active():
    assert field(0.0, np.inf) == (False, 0.0, 0.0)


def test_integer_limits_are_stored_as_floats():
    from energy_aware_controller.control.joint_limit_field import JointLimitField
    field_of_ints = JointLimitField(np.array([-2, -1]), np.array([2, 1]), np.array([1, 1]) * 0.2, 0.025)
    for values in (field_of_ints.lower_rad, field_of_ints.upper_rad, field_of_ints.activation_distance_rad):
        assert values.dtype == np.float64
    np.testing.assert_array_equal(field_of_ints.lower_rad, [-2.0, -1.0])
