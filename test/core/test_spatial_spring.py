"""Spatial spring (eqs. 4–7, 11): fast path vs the paper's matrix form, gradient oracle."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.control.spatial_spring import (
    CoStiffness, SpatialStiffness, co_stiffness, spring_energy_and_wrench, translational_spring_wrench)
from energy_aware_controller.model.so3 import antisymmetric_part, skew, unskew
from helpers import REPO, random_spd

pytestmark = pytest.mark.core


def reference_wrench(g: CoStiffness, r, p):
    """Eqs. (5)-(6) exactly as printed (matrix form), the slow reference."""
    p_hat = skew(p)
    f_hat = (-r.T @ antisymmetric_part(g.translational @ p_hat) @ r
             - antisymmetric_part(g.translational @ r.T @ p_hat @ r)
             - 2.0 * antisymmetric_part(g.coupling @ r))
    m_hat = (-2.0 * antisymmetric_part(g.rotational @ r)
             - antisymmetric_part(g.translational @ r.T @ p_hat @ p_hat @ r)
             - 2.0 * antisymmetric_part(g.coupling @ p_hat @ r))
    return np.concatenate((unskew(f_hat), unskew(m_hat)))


def reference_energy(g: CoStiffness, r, p):
    """Eq. (11) in matrix form plus the constant tr(G_r) (docs/design.md §2)."""
    p_hat = skew(p)
    return (np.trace(g.rotational) - np.trace(g.rotational @ r) - 0.25 * np.trace(p_hat @ g.translational @ p_hat)
            - 0.25 * np.trace(p_hat @ r @ g.translational @ r.T @ p_hat) + np.trace(g.coupling @ r.T @ p_hat))


def anisotropic_stiffness(rng):
    coupling = rng.normal(size=(3, 3)) * 20.0
    return SpatialStiffness(random_spd(rng, 500.0), random_spd(rng, 30.0), coupling + coupling.T)


def test_co_stiffness_definition():
    k = np.diag([1.0, 2.0, 3.0])
    np.testing.assert_allclose(co_stiffness(k), 3.0 * np.eye(3) - k)


@pytest.mark.parametrize("seed", range(5))
def test_fast_path_matches_matrix_form(seed):
    rng = np.random.default_rng(seed)
    g = anisotropic_stiffness(rng).co_stiffnesses()
    r = pin.exp3(rng.normal(size=3))
    p = rng.normal(size=3) * 0.3
    energy, wrench = spring_energy_and_wrench(g, r, p)
    np.testing.assert_allclose(wrench, reference_wrench(g, r, p), rtol=1e-12, atol=1e-9)
    assert energy == pytest.approx(reference_energy(g, r, p), rel=1e-12, abs=1e-9)


def test_translational_part_with_factor():
    rng = np.random.default_rng(3)
    k = random_spd(rng, 10.0)
    g = CoStiffness(co_stiffness(k), np.zeros((3, 3)), np.zeros((3, 3)))
    r, p = pin.exp3(rng.normal(size=3)), rng.normal(size=3)
    np.testing.assert_allclose(translational_spring_wrench(k, co_stiffness(k), r, p, 7.0),
                               7.0 * reference_wrench(g, r, p), rtol=1e-12, atol=1e-12)
    # without a factor: the spring K itself
    np.testing.assert_allclose(translational_spring_wrench(k, co_stiffness(k), r, p),
                               reference_wrench(g, r, p), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_motion_torque_is_minus_energy_gradient(seed):
    """τ_Motion(q) = J_bodyᵀ w = −∂U/∂q (central differences, relative error < 1e-5)."""
    rng = np.random.default_rng(100 + seed)
    model = pin.buildModelFromUrdf(str(REPO / "urdf" / "iiwa7.urdf"))
    data = model.createData()
    frame = model.getFrameId("link_ee")
    g = anisotropic_stiffness(rng).co_stiffnesses()
    goal = pin.SE3(pin.exp3(rng.normal(size=3) * 0.7), rng.normal(size=3) * 0.4)
    q0 = rng.uniform(model.lowerPositionLimit + 0.2, model.upperPositionLimit - 0.2)

    def relative(q):
        pin.framesForwardKinematics(model, data, q)
        h = goal.inverse() * data.oMf[frame]
        return h.rotation, h.translation

    def energy(q):
        return spring_energy_and_wrench(g, *relative(q))[0]

    pin.computeJointJacobians(model, data, q0)
    pin.updateFramePlacements(model, data)
    jacobian = pin.getFrameJacobian(model, data, frame, pin.LOCAL)
    torque = jacobian.T @ spring_energy_and_wrench(g, *relative(q0))[1]
    step = 1e-6
    gradient = np.array([(energy(q0 + step * e) - energy(q0 - step * e)) / (2 * step) for e in np.eye(7)])
    assert np.linalg.norm(torque + gradient) / np.linalg.norm(gradient) < 1e-5


def test_energy_zero_at_goal_positive_elsewhere():
    rng = np.random.default_rng(7)
    for _ in range(200):
        g = anisotropic_stiffness(rng).co_stiffnesses()
        g = CoStiffness(g.translational, g.rotational, np.zeros((3, 3)))  # K_c = 0: U is a sum of squares
        assert spring_energy_and_wrench(g, np.eye(3), np.zeros(3))[0] == pytest.approx(0.0, abs=1e-12)
        r = pin.exp3(rng.normal(size=3))
        p = rng.normal(size=3) * 0.2
        energy, _ = spring_energy_and_wrench(g, r, p)
        assert energy > 0.0
        np.testing.assert_allclose(spring_energy_and_wrench(g, np.eye(3), np.zeros(3))[1], 0.0, atol=1e-12)


def test_isotropic_closed_form():
    """U = ½ k_t |p|² + k_r (1 − cos θ) for K_t = k_t I, K_r = k_r I, K_c = 0."""
    rng = np.random.default_rng(11)
    k_t, k_r = 2000.0, 100.0
    g = SpatialStiffness(k_t * np.eye(3), k_r * np.eye(3), np.zeros((3, 3))).co_stiffnesses()
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        theta = rng.uniform(0.0, np.pi)
        p = rng.normal(size=3) * 0.3
        energy, wrench = spring_energy_and_wrench(g, pin.exp3(axis * theta), p)
        assert energy == pytest.approx(0.5 * k_t * p @ p + k_r * (1 - np.cos(theta)), rel=1e-10)
    # the pure translation case: force −k_t p (in frame 7 with R = I), no moment
    _, wrench = spring_energy_and_wrench(g, np.eye(3), np.array([0.1, 0.0, 0.0]))
    np.testing.assert_allclose(wrench, [-200.0, 0, 0, 0, 0, 0], atol=1e-9)


@pytest.mark.parametrize("kt, message", [
    (np.diag([1.0, -1.0, 1.0]), "positive definite"),
    (np.array([[1.0, 0.5, 0], [0, 1.0, 0], [0, 0, 1.0]]), "symmetric"),
    (np.full((3, 3), np.nan), "finite"),
    (np.eye(2), "3x3"),
])
def test_bad_stiffness_rejected_with_value(kt, message):
    with pytest.raises(ConfigError, match=message) as info:
        SpatialStiffness(kt, np.eye(3), np.zeros((3, 3)))
    assert str(info.value).startswith("translational stiffness K_t must"), str(info.value)


@pytest.mark.parametrize("which, name", [(1, "rotational stiffness K_r"), (2, "coupling stiffness K_c")])
def test_bad_rotational_and_coupling_stiffness_rejected_naming_which(which, name):
    good = [np.eye(3), np.eye(3), np.zeros((3, 3))]
    bad = list(good)
    bad[which] = np.array([[1.0, 0.5, 0], [0, 1.0, 0], [0, 0, 1.0]])  # not symmetric
    with pytest.raises(ConfigError, match=f"{name} must be symmetric"):
        SpatialStiffness(*bad)
    if which == 1:
        bad[1] = np.diag([1.0, -1.0, 1.0])
        with pytest.raises(ConfigError, match=f"{name} must be positive definite"):
            SpatialStiffness(*bad)
    else:  # K_c need not be definite
        bad[2] = np.diag([1.0, -1.0, 1.0])
        SpatialStiffness(*bad)


def test_stiffness_given_as_nine_values_is_stored_as_matrices():
    values = [2.0, 0.1, 0.0, 0.1, 3.0, 0.0, 0.0, 0.0, 4.0]
    stiffness = SpatialStiffness(values, values, values)
    for matrix in (stiffness.translational_n_per_m, stiffness.rotational_nm_per_rad, stiffness.coupling_n_per_rad):
        assert isinstance(matrix, np.ndarray) and matrix.shape == (3, 3)
        np.testing.assert_array_equal(matrix, np.reshape(values, (3, 3)))


def test_symmetry_check_accepts_round_off_and_refuses_real_asymmetry():
    """A stiffness of ~1000 N/m asymmetric by 1e-7 (round-off of a 9-value entry) is
    accepted; off-diagonal terms 0.5 and 0.3 are refused."""
    k = np.diag([1000.0, 1500.0, 2000.0])
    k[0, 1] = 1e-7
    SpatialStiffness(k, np.eye(3), np.zeros((3, 3)))
    asymmetric = np.array([[2000.0, 0.5, 0.0], [0.3, 2000.0, 0.0], [0.0, 0.0, 2000.0]])
    with pytest.raises(ConfigError, match="K_t must be symmetric"):
        SpatialStiffness(asymmetric, np.eye(3), np.zeros((3, 3)))
