"""Two of the stability caps (control/loop_stability.py) through the public tick: B_init
within its share of each joint's damping budget (also for a B below 1 N m s/rad), and
the one scale for the whole spring (cap 3): a spring within its stiffness budget is left
alone, a stiffer one is scaled by a single factor below 1."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.control.loop_stability import B_INIT_SHARE, velocity_feedback_bound
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])


def _pair(translational_n_per_m):
    stiffness = {"stiffness.translational_n_per_m": [translational_n_per_m],
                 "stiffness.rotational_nm_per_rad": [translational_n_per_m / 20.0]}
    return (EnergyAwareController.from_yaml(IIWA_CONFIG, overrides=stiffness, urdf_path=IIWA_URDF),
            EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**stiffness, "stability_caps": False},
                                            urdf_path=IIWA_URDF))


def _motion(controller):
    ee = controller.ee_pose(Q)
    goal = Pose(ee.position_m + np.array([0.005, 0.003, 0.0]), ee.rotation)  # U ≪ E_max: λ = 1
    tick = controller.compute(Q, np.zeros(7), goal)
    assert tick.lam == 1.0
    return tick.motion_torque_nm


def test_a_spring_within_its_budget_is_not_scaled():
    capped, paper = _pair(200.0)
    np.testing.assert_allclose(_motion(capped), _motion(paper), rtol=1e-12, atol=1e-15)


def test_a_stiffer_spring_is_scaled_by_one_factor_below_one():
    capped, paper = _pair(2000.0)
    a, b = _motion(capped), _motion(paper)
    pulled = np.abs(b) > 1e-6
    ratio = a[pulled] / b[pulled]
    assert 0.0 < ratio[0] < 1.0
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)


@pytest.mark.parametrize("damping_nms_per_rad", [0.5, 5.0])
def test_b_init_is_held_within_its_share_of_each_joints_damping_budget(damping_nms_per_rad):
    """B_eff,ii = min(B_ii, share · α_cap m_i / Δt), m_i = 1/(M⁻¹)_ii (B diagonal, β = 1 with
    no spring); at Δt = 10 ms the wrist's three joints are held below B."""
    controller = EnergyAwareController.from_parameters({
        "walls.names": [], "points.names": [], "joint_limits.enabled": False,
        "damping_nms_per_rad": [damping_nms_per_rad], "loop_period_s": 0.01,
        "compensate_gravity": False, "compensate_coriolis": False}, urdf_path=IIWA_URDF)
    config = controller.config
    alpha_cap = velocity_feedback_bound(config.loop_delay_ticks) / config.stability_gain_margin
    q = np.array([0.3, 0.5, -0.2, -1.2, 0.4, 0.7, 0.1])
    model = controller.robot.model
    mass = pin.crba(model, model.createData(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    inertia = 1.0 / np.diag(np.linalg.inv(mass))
    expected = np.minimum(damping_nms_per_rad, B_INIT_SHARE * alpha_cap * inertia / config.loop_period_s)
    assert (expected < damping_nms_per_rad).sum() >= 3 and (expected == damping_nms_per_rad).any()
    dq = np.array([0.01, -0.02, 0.015, 0.01, -0.01, 0.02, 0.01])
    tick = controller.compute(q, dq, controller.ee_pose(q))
    assert tick.beta == 1.0
    np.testing.assert_allclose(tick.damping_torque_nm / dq, expected, rtol=1e-9)
