"""The stiffnesses of eq. (4) as a configuration gives them: integers (a YAML file's
``1000``) are stored as float matrices, and a missing value (YAML ``null``) is refused as
not finite, naming the matrix, not a crash."""
import numpy as np
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.control.spatial_spring import SpatialStiffness

pytestmark = pytest.mark.core


def test_integer_stiffnesses_are_stored_as_float_matrices():
    stiffness = SpatialStiffness([1000, 0, 0, 0, 1500, 0, 0, 0, 2000], [[10, 0, 0], [0, 10, 0], [0, 0, 10]],
                                 [0] * 9)
    for matrix, diagonal in ((stiffness.translational_n_per_m, [1000.0, 1500.0, 2000.0]),
                             (stiffness.rotational_nm_per_rad, [10.0, 10.0, 10.0]),
                             (stiffness.coupling_n_per_rad, [0.0, 0.0, 0.0])):
        assert isinstance(matrix, np.ndarray) and matrix.dtype == np.float64 and matrix.shape == (3, 3)
        assert np.array_equal(matrix, np.diag(diagonal))


def test_a_missing_value_is_refused_as_not_finite():
    values = [1000.0, 0.0, 0.0, 0.0, None, 0.0, 0.0, 0.0, 2000.0]
    with pytest.raises(ConfigError) as error:
        SpatialStiffness(values, np.eye(3), np.zeros((3, 3)))
    assert str(error.value) == ("translational stiffness K_t must be finite, got "
                                "[[1000.0, 0.0, 0.0], [0.0, nan, 0.0], [0.0, 0.0, 2000.0]]")


@pytest.mark.parametrize("k_t, message", [
    # eigenvalues −500, 2500, 2000: an indefinite K_t is named with its smallest eigenvalue
    ([[1000.0, 1500.0, 0.0], [1500.0, 1000.0, 0.0], [0.0, 0.0, 2000.0]],
     "translational stiffness K_t must be positive definite; smallest eigenvalue -500 of "
     "[[1000.0, 1500.0, 0.0], [1500.0, 1000.0, 0.0], [0.0, 0.0, 2000.0]]"),
    # a direction without stiffness (semi-definite) is refused too
    ([[1000.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2000.0]],
     "translational stiffness K_t must be positive definite; smallest eigenvalue 0 of "
     "[[1000.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2000.0]]"),
])
def test_a_stiffness_that_is_not_positive_definite_is_named_with_its_smallest_eigenvalue(k_t, message):
    with pytest.raises(ConfigError) as error:
        SpatialStiffness(k_t, np.eye(3), np.zeros((3, 3)))
    assert str(error.value) == message
