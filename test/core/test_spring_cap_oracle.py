"""The spring's stability cap (control/loop_stability.py, cap 3) against an oracle built from
pinocchio: the scale the tick reports is

    min(1, min_i SPRING_SHARE · κ_budget,i / κ_i),
    κ_i = (λ_max(K_t) |J_v,i|² + λ_max(K_r) |J_ω,i|² + 2 σ_max(K_c) |J_v,i| |J_ω,i|) Δt² / m_i,

with J_v,i, J_ω,i the columns of the flange's Jacobian (pinocchio's ``LOCAL_WORLD_ALIGNED``
frame Jacobian: the flange point's velocity, not the world origin's), m_i = 1 / (M⁻¹)_ii
from pinocchio's mass matrix, and κ_budget,i = min(κ̂(α_i), κ̂(α_cap)) / g the joint's
stiffness budget at its B_init damping α_i = B_eff,ii Δt / m_i (κ̂: ``stiffness_bound``
sampled in ``stiffness_bound_table``, linear between the samples)."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.model.pose import Pose
from energy_aware_controller.control.loop_stability import (B_INIT_SHARE, SPRING_SHARE, stiffness_bound,
                                                            stiffness_bound_table, velocity_feedback_bound)
from helpers import IIWA_URDF, panda_urdf

pytestmark = pytest.mark.core

POSTURES = (np.array([0.4, -0.7, 0.9, -1.3, -0.6, 1.1, 0.3]),
            np.array([-1.1, 0.5, -0.4, -0.8, 1.2, -0.9, 0.7]),
            np.array([0.9, 1.2, 1.4, -0.5, -1.3, 0.4, -1.0]))

SPRINGS = {
    # anisotropic K_t, a soft K_r: the translational term sets the cap
    "translational": {"stiffness.translational_n_per_m": [3000.0, 1000.0, 2000.0],
                      "stiffness.rotational_nm_per_rad": [1.0], "stiffness.coupling_n_per_rad": [0.0],
                      "loop_period_s": 0.002},
    # Table I's spring: the wrist's rotational term sets it
    "table_i": {"stiffness.translational_n_per_m": [2000.0], "stiffness.rotational_nm_per_rad": [100.0],
                "stiffness.coupling_n_per_rad": [0.0], "loop_period_s": 0.001},
    # with a coupling K_c (σ_max = 10 N/rad)
    "coupled": {"stiffness.translational_n_per_m": [4000.0], "stiffness.rotational_nm_per_rad": [5.0],
                "stiffness.coupling_n_per_rad": [10.0, -5.0, 0.0], "loop_period_s": 0.003},
    # a light B_init, below its share of every budget, and two ticks of delay: the budget
    # depends on how much of the damping B_init takes
    "light_damping": {"stiffness.translational_n_per_m": [2000.0], "stiffness.rotational_nm_per_rad": [50.0],
                      "stiffness.coupling_n_per_rad": [0.0], "loop_period_s": 0.002, "loop_delay_ticks": 2,
                      "damping_nms_per_rad": [0.3]},
}


def _expected_scale(controller, parameters, q):
    """The oracle's scale and the index of the joint that sets it."""
    config = controller.config
    model = controller.robot.model
    data = model.createData()
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    inertia = 1.0 / np.diag(np.linalg.inv(mass))
    delay, margin, period = config.loop_delay_ticks, config.stability_gain_margin, config.loop_period_s
    alpha_bound = velocity_feedback_bound(delay)
    alpha_cap = alpha_bound / margin
    table = stiffness_bound_table(delay)
    samples = np.linspace(0.0, alpha_bound, table.size)
    b_init = np.diag(controller.damping_nms_per_rad)
    b_effective = np.minimum(b_init, B_INIT_SHARE * alpha_cap * inertia / period)
    budget = np.minimum(np.interp(b_effective * period / inertia, samples, table),
                        np.interp(alpha_cap, samples, table)) / margin

    translational = np.linalg.eigvalsh(np.diag(parameters["stiffness.translational_n_per_m"])
                                       if len(parameters["stiffness.translational_n_per_m"]) == 3
                                       else parameters["stiffness.translational_n_per_m"][0] * np.eye(3)).max()
    rotational = float(parameters["stiffness.rotational_nm_per_rad"][0])
    coupling_values = parameters["stiffness.coupling_n_per_rad"]
    coupling = np.linalg.svd(np.diag(coupling_values) if len(coupling_values) == 3
                             else coupling_values[0] * np.eye(3), compute_uv=False).max()

    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    frame = model.getFrameId(config.ee_frame)
    jacobian = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
    linear = np.linalg.norm(jacobian[:3], axis=0)
    angular = np.linalg.norm(jacobian[3:], axis=0)
    kappa = (translational * linear ** 2 + rotational * angular ** 2 + 2.0 * coupling * linear * angular) \
        * period ** 2 / inertia
    ratios = SPRING_SHARE * budget / kappa
    return min(1.0, float(ratios.min())), int(np.argmin(ratios))


def test_the_stiffness_table_follows_the_closed_form_bound():
    """The oracle interpolates the table; for d = 1 the bound is α (1 − α) in closed form."""
    table = stiffness_bound_table(1)
    samples = np.linspace(0.0, velocity_feedback_bound(1), table.size)
    np.testing.assert_allclose(table, samples * (1.0 - samples), atol=1e-12)
    assert stiffness_bound(0.3, 1) == pytest.approx(0.21, abs=1e-15)


@pytest.mark.parametrize("spring", sorted(SPRINGS))
@pytest.mark.parametrize("posture", range(len(POSTURES)))
def test_the_spring_cap_scale_matches_the_flange_jacobian_oracle(spring, posture):
    parameters = SPRINGS[spring]
    controller = EnergyAwareController.from_parameters({**parameters, "walls.names": [], "points.names": []},
                                                       urdf_path=IIWA_URDF)
    q = POSTURES[posture]
    expected, binding = _expected_scale(controller, parameters, q)
    assert expected < 1.0  # the cap binds, so its value is visible
    tick = controller.compute(q, np.zeros(7), controller.ee_pose(q))
    assert tick.spring_stability_scale == pytest.approx(expected, rel=1e-9), f"binding joint {binding}"



def test_with_a_prismatic_joint_only_its_translational_stiffness_counts():
    """The Panda with a finger's prismatic joint controlled and its fingertip as the
    end-effector: the light finger binds the cap."""
    parameters = {"robot_description_file": str(panda_urdf()), "base_frame": "panda_link0",
                  "ee_frame": "panda_leftfinger",
                  "joint_names": [f"panda_joint{i}" for i in range(1, 8)] + ["panda_finger_joint1"],
                  "locked_joints.names": ["panda_finger_joint2"], "locked_joints.positions": [0.02],
                  "joint_limits.enabled": False, "joint_limits.activation_distance_rad": [0.2] * 7 + [0.01],
                  "joint_limits.saturation_distance_rad": 0.002, "walls.names": [], "points.names": [],
                  **SPRINGS["table_i"]}
    controller = EnergyAwareController.from_parameters(parameters)
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8, 0.02])
    expected, binding = _expected_scale(controller, parameters, q)
    assert expected < 1.0 and binding == 7
    tick = controller.compute(q, np.zeros(8), controller.ee_pose(q))
    assert tick.spring_stability_scale == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("stiffness_scale", [0.3, 0.8, 1.0])
def test_the_ramps_scale_and_the_caps_multiply(stiffness_scale):
    """The cap is computed for the ramped spring s K (κ_i ∝ s), so the spring applied is
    s · min(1, c₁ / s) K = min(s, c₁) K, c₁ the cap of the full spring."""
    stiffness = {"stiffness.translational_n_per_m": [2000.0], "stiffness.rotational_nm_per_rad": [100.0],
                 "walls.names": [], "points.names": []}
    capped = EnergyAwareController.from_parameters(stiffness, urdf_path=IIWA_URDF)
    paper = EnergyAwareController.from_parameters({**stiffness, "stability_caps": False}, urdf_path=IIWA_URDF)
    q = POSTURES[0]
    ee = capped.ee_pose(q)
    goal = Pose(ee.position_m + np.array([0.004, -0.002, 0.003]), ee.rotation)   # U ≪ E_max: λ = 1
    full_cap = capped.compute(q, np.zeros(7), goal).spring_stability_scale
    assert 0.3 < full_cap < 0.8
    tick = capped.compute(q, np.zeros(7), goal, stiffness_scale)
    reference = paper.compute(q, np.zeros(7), goal)
    assert tick.lam == reference.lam == 1.0
    np.testing.assert_allclose(tick.motion_torque_nm, min(stiffness_scale, full_cap) * reference.motion_torque_nm,
                               rtol=1e-9, atol=1e-12)
