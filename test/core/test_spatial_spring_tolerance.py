"""The stiffness symmetry check's tolerance (eq. 4's K must be symmetric for the spring to
be conservative, eq. 11): an asymmetry of round-off size is accepted, anything more is
refused. The tolerance is 1e-9 of the matrix's largest entry, and 1e-9 absolute for a
matrix whose entries are all below 1 (a light K_r or K_c)."""
import numpy as np
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.control.spatial_spring import SpatialStiffness, validated_stiffness

pytestmark = pytest.mark.core


def coupled_translational(asymmetry_n_per_m):
    """2000 N/m on the diagonal, 1000 N/m between x and y (positive definite), the x–y
    term larger by ``asymmetry_n_per_m`` above the diagonal than below it."""
    k = np.diag([2000.0, 2000.0, 2000.0])
    k[0, 1] = 1000.0 + asymmetry_n_per_m
    k[1, 0] = 1000.0
    return k


def test_an_asymmetry_far_above_round_off_is_refused_for_a_stiff_matrix():
    # relative 1e-7 of the largest entry: a hundred times the tolerance, far from round-off
    with pytest.raises(ConfigError, match="^translational stiffness K_t must be symmetric, got "):
        SpatialStiffness(coupled_translational(2000.0 * 1e-7), np.eye(3), np.zeros((3, 3)))
    # relative 1e-11: round-off size, accepted and stored as given
    stored = SpatialStiffness(coupled_translational(2000.0 * 1e-11), np.eye(3), np.zeros((3, 3)))
    assert stored.translational_n_per_m[0, 1] == 1000.0 + 2000.0 * 1e-11


@pytest.mark.parametrize("name, positive_definite", [("rotational stiffness K_r", True),
                                                      ("coupling stiffness K_c", False)])
def test_below_unit_scale_the_tolerance_is_absolute(name, positive_definite):
    light = np.diag([0.5, 0.5, 0.5])
    light[0, 1] = 1.5e-9  # 1.5 × the absolute tolerance
    with pytest.raises(ConfigError, match=f"^{name} must be symmetric, got "):
        validated_stiffness(light, name, positive_definite)
    light[0, 1] = 0.5e-9  # half the tolerance
    assert validated_stiffness(light, name, positive_definite)[0, 1] == 0.5e-9
