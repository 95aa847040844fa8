"""The core's Python-level helpers around the kernels (used by tools, docs and the
Monte Carlo) and the field-damping kernels, each against its closed form; found
untested by the mutation run."""
import warnings

import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control import EnergyAwareController, InputError
from energy_aware_controller.control.field_damping import (add_joint_limit_damping, add_velocity_limit_damping,
                                                           wall_damping_torque_nm)
from energy_aware_controller.control.joint_limit_field import JointLimitField
from energy_aware_controller.control.saturation import all_finite, saturate_torque_nm
from energy_aware_controller.control.spatial_spring import SpatialStiffness, spring_energy_and_wrench
from helpers import IIWA_CONFIG, IIWA_URDF, random_spd

pytestmark = pytest.mark.core


def test_joint_limit_damping_closed_form():
    stiffness = np.array([0.0, 40.0, 0.0, 9.0])
    mass = np.array([2.0, 0.5, 1.0, 4.0])
    dq = np.array([1.0, -0.3, 2.0, 0.5])
    expected = -2.0 * 0.7 * np.sqrt(stiffness * mass) * dq
    torque = np.zeros(4)
    add_joint_limit_damping(stiffness, mass, dq, 0.7, torque)
    np.testing.assert_allclose(torque, expected, rtol=1e-12)


def test_wall_damping_closed_form():
    rng = np.random.default_rng(2)
    jacobian = rng.normal(size=(3, 7))
    normal = np.array([0.0, 0.6, 0.8])
    a = rng.normal(size=(7, 7))
    inverse_mass = a @ a.T + np.eye(7)
    dq = rng.normal(size=7)
    row = normal @ jacobian
    mass_along = 1.0 / (row @ inverse_mass @ row)
    expected = -2.0 * 0.5 * np.sqrt(300.0 * mass_along) * (row @ dq) * row
    np.testing.assert_allclose(wall_damping_torque_nm(jacobian, normal, 300.0, inverse_mass, dq, 0.5), expected,
                               rtol=1e-12)
    # a point that cannot move along the normal gets no damping
    np.testing.assert_array_equal(wall_damping_torque_nm(np.zeros((3, 7)), normal, 300.0, inverse_mass, dq, 0.5),
                                  0.0)


def test_velocity_limit_damping_only_beyond_the_soft_limit():
    soft = np.array([1.0, 2.0, 0.5])
    torque = np.zeros(3)
    assert not add_velocity_limit_damping(np.array([0.9, -2.0, 0.1]), soft, np.full(3, 10.0), torque)
    assert not torque.any()
    assert add_velocity_limit_damping(np.array([1.5, -2.25, 0.1]), soft, np.array([10.0, 4.0, 1.0]), torque)
    np.testing.assert_allclose(torque, [-5.0, 1.0, 0.0], rtol=1e-12)


def test_joint_limit_field_helpers():
    field = JointLimitField(np.array([-2.0, -1.0]), np.array([2.0, 1.0]), 0.2, 0.025)
    assert not field.torque_nm(np.array([0.0, 0.0])).any()
    q = np.array([-1.9, 0.95])
    torque = field.torque_nm(q)
    expected = [0.025 / 0.1 ** 2 * (1 / 0.1 - 1 / 0.2), -0.025 / 0.05 ** 2 * (1 / 0.05 - 1 / 0.2)]
    np.testing.assert_allclose(torque, expected, rtol=1e-12)
    # integer joint positions are read as radians, not truncated
    np.testing.assert_allclose(field.torque_nm(np.array([-2, 1])), field.torque_nm(np.array([-2.0, 1.0])))


def test_spring_helpers_and_scaling():
    rng = np.random.default_rng(6)
    coupling = rng.normal(size=(3, 3)) * 5.0
    g = SpatialStiffness(random_spd(rng, 300.0), random_spd(rng, 20.0), coupling + coupling.T).co_stiffnesses()
    r, p = pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.2
    energy, wrench = spring_energy_and_wrench(g, r, p)
    energy_half, wrench_half = spring_energy_and_wrench(g.scaled(0.5), r, p)  # eq. (12): linear in G
    assert energy_half == pytest.approx(0.5 * energy, rel=1e-12)
    np.testing.assert_allclose(wrench_half, 0.5 * wrench, rtol=1e-12, atol=1e-12)


def test_saturation_helper_and_finite_check():
    torque, clipped = saturate_torque_nm(np.array([5.0, -50.0, 0.5]), np.array([1.0, 40.0, 1.0]))
    np.testing.assert_array_equal(torque, [1.0, -40.0, 0.5])
    assert clipped.dtype == bool
    np.testing.assert_array_equal(clipped, [True, True, False])
    assert all_finite(np.array([1e200, -1e200, 0.0]))
    assert not all_finite(np.array([0.0, np.nan])) and not all_finite(np.array([np.inf]))
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)
    # huge but finite values (their sum overflows) are finite: not refused, and no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(controller.checked_joint_vector(np.full(7, 1.7e308), "q"),
                                      np.full(7, 1.7e308))
    for bad in ([0, 0, 0, np.inf, 0, 0, 0], [np.inf, -np.inf, 0, 0, 0, 0, 0], [1.7e308, np.nan, 0, 0, 0, 0, 0]):
        with pytest.raises(InputError, match="finite"):
            controller.checked_joint_vector(np.array(bad), "q")


def test_beta_is_one_when_the_damping_power_vanishes():
    """Eq. (15) divides by q̇ᵀBq̇: below 1e-12 W it is 1 (β stays finite as q̇ → 0), even
    if the spring's power exceeds P_max there; above it, the paper's value."""
    from energy_aware_controller.control.damping_injection import damping_scaling_factor_from_powers

    assert damping_scaling_factor_from_powers(1.0, 1e-13, 0.5) == 1.0
    assert damping_scaling_factor_from_powers(1.0, 0.1, 0.5) == pytest.approx(5.0)
    assert damping_scaling_factor_from_powers(0.55, 0.1, 0.5) == 1.0  # P = 0.45 W ≤ P_max
