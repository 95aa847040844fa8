"""Joint limit avoidance (eqs. 23–24) against Table I numbers and its stated properties."""
import numpy as np
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.control.joint_limit_field import JointLimitField

pytestmark = pytest.mark.core

LIMIT = np.deg2rad(120.0)


def field(**kw):
    args = dict(lower_rad=np.array([-LIMIT]), upper_rad=np.array([LIMIT]), activation_distance_rad=0.2,
                gain_omega=0.025)
    args.update(kw)
    return JointLimitField(**args)


def test_table_one_value_at_a_tenth_of_a_radian():
    f = field()
    # Ω/q² (1/q − 1/q_J) = 0.025/0.01 · (10 − 5) = 12.5 N m, away from the limit
    assert f.torque_nm(np.array([-LIMIT + 0.1]))[0] == pytest.approx(12.5)
    assert f.torque_nm(np.array([LIMIT - 0.1]))[0] == pytest.approx(-12.5)


def test_zero_beyond_activation_and_monotonic_inside():
    f = field()
    for q in np.linspace(-LIMIT + 0.2001, LIMIT - 0.2001, 50):
        assert f.torque_nm(np.array([q]))[0] == 0.0
    distances = np.linspace(0.19, 0.021, 40)
    torques = [f.torque_nm(np.array([-LIMIT + d]))[0] for d in distances]
    assert np.all(np.diff(torques) > 0.0)  # grows as the distance shrinks
    assert torques[0] > 0.0


@pytest.mark.parametrize("past", [0.0, 0.01, 0.02, 0.3])
def test_saturated_at_and_past_the_limit(past):
    f = field()
    saturated = f.torque_nm(np.array([-LIMIT + f.saturation_distance_rad]))[0]
    assert f.torque_nm(np.array([-LIMIT - past]))[0] == pytest.approx(saturated)
    assert f.torque_nm(np.array([LIMIT + past]))[0] == pytest.approx(-saturated)
    assert np.isfinite(saturated) and saturated > 0.0


def test_per_joint_activation_distances():
    f = JointLimitField(np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([0.1, 0.3]), 0.025)
    torque = f.torque_nm(np.array([-0.85, -0.85]))
    assert torque[0] == 0.0 and torque[1] > 0.0


@pytest.mark.parametrize("kwargs, message", [
    (dict(activation_distance_rad=0.0), "activation"),
    (dict(activation_distance_rad=np.nan), "finite"),
    (dict(gain_omega=-1.0), "Omega"),
    (dict(upper_rad=np.array([-LIMIT])), "upper limit"),
    (dict(activation_distance_rad=3.0), "overlaps"),
    (dict(lower_rad=np.array([-1.0, -1.0])), "equal lengths"),
])
def test_bad_settings_rejected(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        field(**kwargs)
