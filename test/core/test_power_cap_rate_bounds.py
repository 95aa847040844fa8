"""The power cap's rate limit (control/loop_stability.py, cap 5) keeps β ≥ 1 and the motion
torque's scale s in [0, 1] whatever the last tick's scales it starts from: s moves from
the last s by at most power_cap_rate_per_s · Δt but never above 1 (the motion torque is
never amplified) and β never below 1."""
import numpy as np
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_URDF

pytestmark = pytest.mark.core

Q = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])


@pytest.mark.parametrize("last_s, last_beta, expected_s", [(1.5, 1.0, 1.0), (1.01, 0.5, 1.0), (-0.5, 1.0, 0.0)])
def test_the_motion_scale_stays_in_zero_one_and_beta_at_least_one(last_s, last_beta, expected_s):
    """At rest (no power: eq. (15) gives s = 1, β = 1): from a last s above 1 the scale is 1
    at once, from one below 0 it is 0 (0.02 is one step at 20/s and 1 ms), β stays 1."""
    controller = EnergyAwareController.from_parameters({"walls.names": [], "points.names": [],
                                                        "joint_limits.enabled": False}, urdf_path=IIWA_URDF)
    ee = controller.ee_pose(Q)
    goal = Pose(ee.position_m + np.array([0.03, 0.0, -0.02]), ee.rotation)
    free = controller.compute_checked(Q, np.zeros(7), goal, 1.0, 0.001)  # at rest: no power, s = 1, β = 1
    assert free.motion_scale == 1.0 and free.beta == 1.0
    tick = controller.compute_checked(Q, np.zeros(7), goal, 1.0, 0.001,
                                      last_scales=np.array([1.0, last_s, last_beta]))
    assert controller.config.power_cap_rate_per_s * controller.config.loop_period_s == pytest.approx(0.02)
    assert tick.motion_scale == expected_s and tick.beta == 1.0
    np.testing.assert_allclose(tick.motion_torque_nm, tick.motion_scale * free.motion_torque_nm, rtol=1e-12,
                               atol=1e-12)
