"""JointLimitField's settings (eqs. 23–24): each bad value is refused with a message naming
it (full text), each boundary of the valid ranges on its right side, and what a valid
field stores (float arrays, a per-joint activation distance, a read-only table)."""
import re

import numpy as np
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.control.joint_limit_field import JointLimitField

pytestmark = pytest.mark.core

LOWER = np.array([-2.0, -1.0, -0.5])
UPPER = np.array([2.0, 1.0, 0.5])


def make(**kw):
    args = dict(lower_rad=LOWER, upper_rad=UPPER, activation_distance_rad=0.2, gain_omega=0.025)
    args.update(kw)
    return JointLimitField(**args)


def refused(message, **kw):
    with pytest.raises(ConfigError) as error:
        make(**kw)
    assert re.fullmatch(re.escape(message), str(error.value)), str(error.value)


@pytest.mark.parametrize("kwargs, message", [
    (dict(lower_rad=np.array([-2.0, -1.0])),
     "joint limits need equal lengths: lower (2,), upper (3,), activation distance (2,)"),
    (dict(upper_rad=np.array([2.0, 1.0])),
     "joint limits need equal lengths: lower (3,), upper (2,), activation distance (3,)"),
    (dict(activation_distance_rad=np.array([0.2, 0.2])),
     "joint limits need equal lengths: lower (3,), upper (3,), activation distance (2,)"),
    (dict(lower_rad=np.array([[-2.0, -1.0, -0.5]]), upper_rad=np.array([[2.0, 1.0, 0.5]])),
     "joint limits need equal lengths: lower (1, 3), upper (1, 3), activation distance (1, 3)"),
])
def test_shapes_must_agree_named_with_every_shape(kwargs, message):
    refused(message, **kwargs)


@pytest.mark.parametrize("kwargs, message", [
    (dict(lower_rad=np.array([-2.0, np.nan, -0.5])), "joint lower limit must be finite, got [-2.0, nan, -0.5]"),
    (dict(upper_rad=np.array([2.0, 1.0, np.inf])), "joint upper limit must be finite, got [2.0, 1.0, inf]"),
    (dict(activation_distance_rad=np.array([0.2, -np.inf, 0.2])),
     "joint activation distance must be finite, got [0.2, -inf, 0.2]"),
])
def test_non_finite_values_are_named(kwargs, message):
    refused(message, **kwargs)


def test_an_upper_limit_not_above_the_lower_one_names_its_joint():
    # joint 2 (1-based) has equal limits: refused (a zero range), the first bad joint named
    refused("joint 2: upper limit 1.0 must exceed lower limit 1.0",
            lower_rad=np.array([-2.0, 1.0, 0.5]), upper_rad=np.array([2.0, 1.0, -0.5]))
    refused("joint 3: upper limit -0.5 must exceed lower limit 0.5",
            lower_rad=np.array([-2.0, -1.0, 0.5]), upper_rad=np.array([2.0, 1.0, -0.5]))


def test_activation_distances_must_be_positive():
    refused("joint limit activation distances must be > 0 rad, got [0.2, 0.0, 0.2]",
            activation_distance_rad=np.array([0.2, 0.0, 0.2]))
    refused("joint limit activation distances must be > 0 rad, got [0.2, 0.2, -0.1]",
            activation_distance_rad=np.array([0.2, 0.2, -0.1]))
    # a small positive distance is valid (with a saturation distance below it)
    tiny = make(activation_distance_rad=1e-3, saturation_distance_rad=5e-4)
    assert np.array_equal(tiny.activation_distance_rad, np.full(3, 1e-3))


def test_zones_may_meet_in_the_middle_but_not_overlap():
    # joint 2's range is 2 rad: two zones of 1 rad meet at q = 0 (valid); 1.25 rad overlap
    met = make(activation_distance_rad=np.array([0.2, 1.0, 0.2]))
    assert np.array_equal(met.activation_distance_rad, [0.2, 1.0, 0.2])
    refused("joint 2: activation distance 1.25 rad overlaps from both limits (range 2 rad)",
            activation_distance_rad=np.array([0.2, 1.25, 0.2]))
    refused("joint 3: activation distance 0.75 rad overlaps from both limits (range 1 rad)",
            activation_distance_rad=np.array([0.2, 0.2, 0.75]))
    # the first joint whose zones overlap is named, not one with room to spare (joint 1:
    # 2 × 1.5 rad of its 4 rad range)
    refused("joint 3: activation distance 0.75 rad overlaps from both limits (range 1 rad)",
            activation_distance_rad=np.array([1.5, 0.2, 0.75]))
    # nor a joint whose zones only meet (joint 2)
    refused("joint 3: activation distance 0.75 rad overlaps from both limits (range 1 rad)",
            activation_distance_rad=np.array([0.2, 1.0, 0.75]))


def test_gain_omega_finite_and_not_negative():
    assert make(gain_omega=0.0).gain_omega == 0.0
    for gain in (-1e-9, float("inf"), float("nan")):
        refused(f"joint limit gain Omega must be finite and >= 0, got {gain!r}", gain_omega=gain)


def test_saturation_distance_strictly_inside_the_smallest_activation_distance():
    activation = np.array([0.3, 0.25, 0.4])
    assert make(activation_distance_rad=activation, saturation_distance_rad=0.249).saturation_distance_rad == 0.249
    for saturation in (0.0, -0.01, 0.25, 0.3, float("nan"), float("inf")):
        refused(f"joint limit saturation distance must be in (0, 0.25) rad, got {saturation!r}",
                activation_distance_rad=activation, saturation_distance_rad=saturation)


def test_a_valid_field_stores_float_arrays_and_a_read_only_table():
    f = JointLimitField([-2, -1], [2, 1], 1, 0.025, 0.5)  # lists and integers
    for values, expected in ((f.lower_rad, [-2.0, -1.0]), (f.upper_rad, [2.0, 1.0]),
                             (f.activation_distance_rad, [1.0, 1.0])):
        assert isinstance(values, np.ndarray) and values.dtype == np.float64
        assert values.tolist() == expected
    per_joint = JointLimitField(np.array([-2, -1]), np.array([2, 1]), np.array([1, 1]), 0.025, 0.5)
    assert per_joint.activation_distance_rad.dtype == np.float64
    assert per_joint.activation_distance_rad.tolist() == [1.0, 1.0]
    assert f.table.dtype == np.float64 and f.table.shape == (3, 2)
    assert f.table.tolist() == [[-2.0, -1.0], [2.0, 1.0], [1.0, 1.0]]
    assert f.table.flags.c_contiguous and not f.table.flags.writeable
    with pytest.raises(ValueError):
        f.table[0, 0] = 0.0
    # the scalar activation distance applies to every joint: in joint 2's zone (range 2 rad,
    # zones of 1 rad) at 0.5 rad from its lower limit, eq. (23): Ω/q² (1/q − 1/q_J) = 0.025/0.25 · 1
    torque = f.torque_nm(np.array([0.0, -0.5]))
    assert torque[0] == 0.0
    assert torque[1] == pytest.approx(0.1)
