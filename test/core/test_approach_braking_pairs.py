"""The approach braking (control/field_damping.py, ``wall_approach.*``) over several pairs and
within the stability budget (control/loop_stability.py, cap 1): each braking pair counts
once and adds its own force; a point at rest where the allowed speed is zero is not
braked; a small deceleration or a long time constant brakes like any other; with the
caps on, the braking gain (m/τ) nᵀJ_v ⊗ nᵀJ_v shares each joint's damping budget
α_cap m_i/Δt − B_eff,ii and is scaled down by one factor where it would exceed it.

Oracles: pinocchio's flange Jacobian and mass matrix (the effective mass m along the
push, m_i = 1/(M⁻¹)_ii), the sum of the pairs' separate changes."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.control.loop_stability import B_INIT_SHARE, velocity_feedback_bound
from helpers import IIWA_CONFIG, IIWA_URDF
from test_approach_braking import C3_HEIGHT_M, SATURATION_M, flange_above_c3, flange_row_and_mass
from test_loop_stability import mass_matrix

pytestmark = pytest.mark.core

# C3 alone (C1, C2 and the joint limits off: their damping would take its own share of the
# budget), no spring (the goal is where the flange is), no rate limit, no gravity
ONLY_C3 = {"compensate_gravity": False, "compensate_coriolis": False, "torque_rate_limit_nm_per_s": 0.0,
           "walls.C1.enabled": False, "walls.C2.enabled": False, "joint_limits.enabled": False}


def controller(deceleration_m_per_s2, time_constant_s, points, caps=False):
    return EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        **ONLY_C3, "stability_caps": caps, "wall_approach.deceleration_m_per_s2": deceleration_m_per_s2,
        "wall_approach.time_constant_s": time_constant_s, "walls.C3.points": points}, urdf_path=IIWA_URDF)


def falling(height_m, deceleration_m_per_s2, too_fast_m_per_s):
    """The flange ``height_m`` above C3, falling towards it ``too_fast_m_per_s`` faster
    than allowed; its row nᵀJ_v and effective mass along the push."""
    probe = controller(deceleration_m_per_s2, 0.02, ["flange"])
    q = flange_above_c3(probe, height_m)
    row, mass = flange_row_and_mass(probe, q)
    allowed = np.sqrt(2.0 * deceleration_m_per_s2 * (height_m - SATURATION_M))
    return q, -row / (row @ row) * (allowed + too_fast_m_per_s), row, mass


def tick(ctrl, q, dq):
    return ctrl.compute_checked(q, dq, ctrl.ee_pose(q), 1.0, 0.001)


def test_each_braking_pair_counts_once_and_adds_its_own_force():
    q, dq, _, _ = falling(0.1, 4.0, 1.5)
    off = tick(controller(0.0, 0.02, ["flange", "link_7"]), q, dq)
    both = tick(controller(4.0, 0.02, ["flange", "link_7"]), q, dq)
    flange = tick(controller(4.0, 0.02, ["flange"]), q, dq)
    link_7 = tick(controller(4.0, 0.02, ["link_7"]), q, dq)
    assert (off.braking_pairs, flange.braking_pairs, link_7.braking_pairs, both.braking_pairs) == (0, 1, 1, 2)
    np.testing.assert_allclose(both.torque_unsaturated_nm - off.torque_unsaturated_nm,
                               (flange.torque_unsaturated_nm - off.torque_unsaturated_nm)
                               + (link_7.torque_unsaturated_nm - off.torque_unsaturated_nm), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("height_m", [0.003, -0.01])  # inside the saturation distance, behind the wall
def test_a_point_at_rest_where_no_speed_is_allowed_is_not_braked(height_m):
    braked = controller(4.0, 0.02, ["flange"])
    q = flange_above_c3(braked, height_m)
    assert tick(braked, q, np.zeros(7)).braking_pairs == 0


@pytest.mark.parametrize("deceleration_m_per_s2, time_constant_s", [(0.5, 0.02), (4.0, 10.0)])
def test_a_small_deceleration_or_a_long_time_constant_brakes_with_the_stated_force(deceleration_m_per_s2,
                                                                                    time_constant_s):
    """F = (m/τ)·0.5 N along the push; with τ = 10 s the gain m/τ is below 1 N s/m."""
    q, dq, row, mass = falling(0.2, deceleration_m_per_s2, 0.5)
    assert (mass / time_constant_s < 1.0) == (time_constant_s == 10.0)
    braked = tick(controller(deceleration_m_per_s2, time_constant_s, ["flange"]), q, dq)
    off = tick(controller(0.0, time_constant_s, ["flange"]), q, dq)
    assert braked.braking_pairs == 1
    np.testing.assert_allclose(braked.torque_unsaturated_nm - off.torque_unsaturated_nm,
                               row * (mass / time_constant_s) * 0.5, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("time_constant_s", [0.02, 0.0002])  # within the budget, beyond it
def test_with_the_caps_the_braking_shares_each_joints_damping_budget(time_constant_s):
    q, dq, row, mass = falling(0.2, 4.0, 0.5)
    braking = controller(4.0, time_constant_s, ["flange"], caps=True)
    config = braking.config
    inertia = 1.0 / np.diag(np.linalg.inv(mass_matrix(braking, q)))
    budget = velocity_feedback_bound(config.loop_delay_ticks) / config.stability_gain_margin * inertia \
        / config.loop_period_s
    remaining = budget - np.minimum(np.diag(braking.damping_nms_per_rad), B_INIT_SHARE * budget)
    gain = mass / time_constant_s
    scale = min(1.0, float(np.min(remaining[row != 0.0] / (gain * row[row != 0.0] ** 2))))
    assert (scale == 1.0) == (time_constant_s == 0.02)
    braked = tick(braking, q, dq)
    off = tick(controller(0.0, time_constant_s, ["flange"], caps=True), q, dq)
    assert braked.beta == off.beta == 1.0
    np.testing.assert_allclose(braked.torque_unsaturated_nm - off.torque_unsaturated_nm,
                               scale * gain * 0.5 * row, rtol=1e-6, atol=1e-12)


def point_row_mass_and_height(ctrl, q, frame):
    """nᵀJ_v along C3's push (+z) of a point at ``frame``'s origin, its effective mass
    along it and its height above C3 (pinocchio)."""
    model = ctrl.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    row = pin.computeFrameJacobian(model, data, q, ctrl.robot.frame_id(frame), pin.LOCAL_WORLD_ALIGNED)[2]
    height = data.oMf[ctrl.robot.frame_id(frame)].translation[2] - C3_HEIGHT_M
    return row, 1.0 / (row @ np.linalg.solve(mass_matrix(ctrl, q), row)), height


def test_two_braking_pairs_share_the_budget_by_their_summed_gains():
    """With the caps on, the flange's and link_7's braking gains add up on each joint
    before the budget scales them: s = min(1, min_i remaining_i / Σ_pairs (m/τ) row_i²)."""
    deceleration, time_constant = 4.0, 0.0002
    q, dq, _, _ = falling(0.1, deceleration, 1.5)
    braking = controller(deceleration, time_constant, ["flange", "link_7"], caps=True)
    config = braking.config
    inertia = 1.0 / np.diag(np.linalg.inv(mass_matrix(braking, q)))
    budget = velocity_feedback_bound(config.loop_delay_ticks) / config.stability_gain_margin * inertia \
        / config.loop_period_s
    remaining = budget - np.minimum(np.diag(braking.damping_nms_per_rad), B_INIT_SHARE * budget)
    force, gain = np.zeros(7), np.zeros(7)
    for frame in ("link_ee", "link_7"):
        row, mass, height = point_row_mass_and_height(braking, q, frame)
        excess = -row @ dq - np.sqrt(2.0 * deceleration * max(height - SATURATION_M, 0.0))
        assert excess > 0.0
        force += mass / time_constant * excess * row
        gain += mass / time_constant * row ** 2
    scale = min(1.0, float(np.min(remaining[gain > 0.0] / gain[gain > 0.0])))
    assert scale < 1.0
    braked = tick(braking, q, dq)
    off = tick(controller(0.0, time_constant, ["flange", "link_7"], caps=True), q, dq)
    assert braked.braking_pairs == 2 and braked.beta == off.beta == 1.0
    np.testing.assert_allclose(braked.torque_unsaturated_nm - off.torque_unsaturated_nm, scale * force,
                               rtol=1e-6, atol=1e-12)


def test_a_point_that_cannot_move_along_the_push_is_not_braked():
    """A point 0.1-0.2 µm off link_2's origin, 3 mm above a wall (inside the saturation
    distance: no speed allowed), approaching it at 0.4 µm/s: its mobility along the push
    (nᵀJ_v M⁻¹ J_vᵀn ≈ 1e-14 1/kg) is below the threshold, so it gets no braking gain and
    is not counted as a braking pair."""
    q = np.array([0.3, 0.5, -0.2, -1.2, 0.4, 0.7, 0.1])
    offset = np.array([1e-7, 2e-7, 1e-7])
    probe = EnergyAwareController.from_parameters({"walls.names": [], "points.names": []}, urdf_path=IIWA_URDF)
    model = probe.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    frame = probe.robot.frame_id("link_2")
    placement = data.oMf[frame]
    point = placement.act(offset)
    jacobian = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
    lever = point - placement.translation
    row = (jacobian[:3] + np.cross(jacobian[3:].T, lever).T)[2]       # +z: the wall's push
    height = point[2] - 0.003
    ctrl = EnergyAwareController.from_parameters({
        "points.names": ["p"], "points.p.link": "link_2", "points.p.offset_m": offset.tolist(),
        "walls.names": ["floor"], "walls.floor.corners_m": [-1, -1, height, 1, -1, height, 1, 1, height, -1, 1, height],
        "walls.floor.allowed_direction": [0.0, 0.0, 1.0], "walls.floor.points": ["p"],
        "wall_approach.deceleration_m_per_s2": 4.0, "stability_caps": False, "joint_limits.enabled": False,
        "compensate_gravity": False, "compensate_coriolis": False}, urdf_path=IIWA_URDF)
    dq = np.array([3.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert row @ np.linalg.solve(mass_matrix(ctrl, q), row) < 1e-12 and -row @ dq > 1e-7
    tick = ctrl.compute_checked(q, dq, ctrl.ee_pose(q), 1.0, 0.001)
    assert tick.wall_contacts and tick.wall_contacts[0].signed_distance_m == pytest.approx(0.003)
    assert tick.braking_pairs == 0
