"""CoStiffness (eq. 7) as the kernels receive it: K_t recovered from G_t
(tr(G) I − G = K, since tr G = ½ tr K), the coupling flag, and the read-only stack
(K_t, G_t, G_r, G_c); ``scaled(λ)`` is eq. (12)."""
import numpy as np
import pytest

from energy_aware_controller.control.spatial_spring import CoStiffness, SpatialStiffness

pytestmark = pytest.mark.core

K_T = np.array([[900.0, 120.0, -40.0], [120.0, 1400.0, 60.0], [-40.0, 60.0, 2100.0]])
K_R = np.array([[30.0, 2.0, 0.0], [2.0, 45.0, -3.0], [0.0, -3.0, 60.0]])
K_C = np.array([[0.0, 4.0, 0.0], [4.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def test_translational_stiffness_is_the_k_t_the_co_stiffness_came_from():
    g = SpatialStiffness(K_T, K_R, K_C).co_stiffnesses()
    np.testing.assert_allclose(g.translational_stiffness, K_T, rtol=0.0, atol=1e-12)
    # eq. (12): the scaled spring's K_t is λ K_t
    np.testing.assert_allclose(g.scaled(0.25).translational_stiffness, 0.25 * K_T, rtol=0.0, atol=1e-12)


def test_the_stack_holds_k_t_and_the_three_co_stiffnesses_read_only():
    g = SpatialStiffness(K_T, K_R, K_C).co_stiffnesses()
    expected = [K_T, 0.5 * np.trace(K_T) * np.eye(3) - K_T, 0.5 * np.trace(K_R) * np.eye(3) - K_R,
                0.5 * np.trace(K_C) * np.eye(3) - K_C]
    assert g.stack.shape == (4, 3, 3) and g.stack.dtype == np.float64 and g.stack.flags.c_contiguous
    for i, matrix in enumerate(expected):
        np.testing.assert_allclose(g.stack[i], matrix, rtol=0.0, atol=1e-12)
    assert not g.stack.flags.writeable
    with pytest.raises(ValueError):
        g.stack[0, 0, 0] = 0.0


def test_the_coupling_flag_is_set_by_any_non_zero_coupling_entry():
    assert SpatialStiffness(K_T, K_R, K_C).co_stiffnesses().has_coupling is True
    assert SpatialStiffness(K_T, K_R, np.zeros((3, 3))).co_stiffnesses().has_coupling is False
    single = np.zeros((3, 3))
    single[2, 2] = 1e-3  # one entry: G_c = ½ tr(K_c) I − K_c has three non-zero entries, six zeros
    assert SpatialStiffness(K_T, K_R, single).co_stiffnesses().has_coupling is True
    assert CoStiffness(np.eye(3), np.eye(3), single).has_coupling is True
