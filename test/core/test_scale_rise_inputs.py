"""The rise limit of λ (eq. 12) and of the motion scale (``scale_rise_per_s``,
control/loop_stability.py cap 4) needs only those two of the last tick: with
``last_scales`` = (λ, s) they rise at most ``scale_rise_per_s`` · Δt_configured from
them, as with the loop's (λ, s, β); without last scales they take their eq. (12)/(15)
values at once."""
import numpy as np
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_URDF

pytestmark = pytest.mark.core

Q = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])
RISE_PER_S = 10.0


@pytest.mark.parametrize("last", [np.array([0.03, 0.3]), np.array([0.03, 0.3, 1.0])])
def test_lambda_and_the_motion_scale_rise_from_the_last_ticks(last):
    controller = EnergyAwareController.from_parameters({
        "walls.names": [], "points.names": [], "joint_limits.enabled": False, "scale_rise_per_s": RISE_PER_S,
        "power_cap_rate_per_s": 0.0, "motion_torque_rise_nm_per_s": 0.0}, urdf_path=IIWA_URDF)
    ee = controller.ee_pose(Q)
    goal = Pose(ee.position_m + np.array([0.15, 0.1, -0.1]), ee.rotation)   # U > E_max: λ < 1
    dq = np.full(7, 0.05)
    free = controller.compute_checked(Q, dq, goal, 1.0, 0.001)
    step = RISE_PER_S * controller.config.loop_period_s
    assert last[0] + step < free.lam < 1.0
    held = controller.compute_checked(Q, dq, goal, 1.0, 0.001, last_scales=last)
    assert held.lam == pytest.approx(last[0] + step, rel=1e-12)
    assert held.motion_scale == pytest.approx(min(free.motion_scale, last[1] + step), rel=1e-12)
