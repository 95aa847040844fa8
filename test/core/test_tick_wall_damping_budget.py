"""The walls' damping (control/field_damping.py) shares what each joint's damping budget
leaves (control/loop_stability.py): every active pair p with a damping ratio ζ adds
c_p = 2 ζ √(k_p m_p) along its push (k_p the pair's stiffness after the walls' cap, m_p =
1 / (r_p M⁻¹ r_pᵀ), r_p = nᵀ J_v of the point), and where the pairs together ask a joint for
more than its budget leaves, Σ_p c_p r_p,i² > α_cap m_i/Δt − B_eff,i, all of it is scaled by

    s = min(1, min_i (α_cap m_i/Δt − B_eff,i) / Σ_p c_p r_p,i²),
    τ_field damping = −s Σ_p c_p (r_p · q̇) r_p,

with M, J from pinocchio, the approach braking off; a joint inside its limit zone has its
field's damping g_JLA,i first (test_tick_joint_limit_cap.py's oracle) and the walls share
what that leaves. The soft velocity limits (``velocity_limits.fraction`` of the URDF's
velocities) share it with them: a joint beyond its limit v adds −d (q̇_i − clip(q̇_i, ±v))
with the gain d to its row of the sum and d to its Σ."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.loop_stability import B_INIT_SHARE, velocity_feedback_bound
from energy_aware_controller.control.wall_pairs import PAIR_DAMPING, PAIR_STIFFNESS
from helpers import joint_space_inertia
from test_loop_stability import controller_for
from test_tick_joint_limit_cap import field_oracle
from test_wall_cap_joint_limit import NORMALS, posture

pytestmark = pytest.mark.core


@pytest.mark.parametrize("x_m, z_m, pairs, fraction", [(0.45, 0.108, 5, 0.0), (0.35, 0.108, 2, 0.0),
                                                       (0.45, 0.3, 2, 0.0), (0.45, 0.3, 2, 0.15),
                                                       (0.35, 0.3, 0, 0.15)])
def test_the_walls_damping_shares_each_joints_budget(x_m, z_m, pairs, fraction):
    controller = controller_for(1, **{"wall_approach.deceleration_m_per_s2": 0.0,
                                      "velocity_limits.fraction": fraction, "velocity_limits.gain_nms_per_rad": 30.0})
    config = controller.config
    q = posture(controller, x_m, z_m, [0.0, 0.6, 0.0, -1.6, 0.0, 1.0, 0.0])
    dq = np.array([0.3, -0.4, 0.2, 0.5, -0.3, 0.6, 0.1])
    tick = controller.compute_checked(q, dq, controller.ee_pose(q), 1.0, config.loop_period_s)
    model = controller.robot.model
    data = model.createData()
    _, mass_inverse, inertia = joint_space_inertia(controller, q)
    alpha_cap = velocity_feedback_bound(config.loop_delay_ticks) / config.stability_gain_margin
    budget = alpha_cap * inertia / config.loop_period_s
    field_gain = field_oracle(controller, q)[3]
    assert bool(field_gain.any()) == (x_m == 0.35)  # A4 in its zone there
    left = budget - np.minimum(np.diag(controller.damping_nms_per_rad), B_INIT_SHARE * budget) - field_gain
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    walls, names = tick.contact_names
    table = tick.contact_table
    gain, damping = np.zeros(7), np.zeros(7)
    soft = fraction * model.velocityLimit
    beyond = np.abs(dq) > soft
    if fraction > 0.0:
        assert 2 <= beyond.sum() < 7
        gain += 30.0 * beyond
        damping -= 30.0 * (dq - np.clip(dq, -soft, soft))
    for u, w in zip(*np.nonzero(table[:, :, 0]) if table is not None else ()):
        record = table[u, w]
        frame = model.getFrameId(next(p for p in controller.points if p.name == names[u]).link)
        row = NORMALS[walls[w]] @ pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        coefficient = 2.0 * record[PAIR_DAMPING] * np.sqrt(record[PAIR_STIFFNESS] * (1.0 / (row @ mass_inverse @ row)))
        gain += coefficient * row ** 2
        damping -= coefficient * (row @ dq) * row
    assert len(tick.wall_contacts) == pairs
    loaded = gain > 0.0
    scale = min(1.0, float(np.min(left[loaded] / gain[loaded])))
    if pairs == 5 or fraction > 0.0:
        assert scale < 0.95  # the budget binds here
    np.testing.assert_allclose(tick.field_damping_torque_nm, scale * damping - field_gain * dq, rtol=1e-9,
                               atol=1e-12)


@pytest.mark.parametrize("fraction, limit_gain", [(0.05, 30.0), (0.02, 0.1), (0.02, 0.05)])
def test_beta_keeps_within_what_the_shared_damping_leaves(fraction, limit_gain):
    """β's stability cap after the shared damping: β ≤ min_i (B_eff,i + left_i − s G_i) / B_eff,i
    with G_i the soft velocity limits' gain on joint i, s their share of the budget (above)
    and left_i what B_eff and the joint-limit field leave; the spring pulling hard with the
    arm moving along (eq. (15) wants more than the cap), joints beyond their limits."""
    from energy_aware_controller.model.pose import Pose
    from test_loop_stability import Q_START

    controller = controller_for(1, **{f"walls.{w}.enabled": False for w in ("C1", "C2", "C3")},
                                **{"velocity_limits.fraction": fraction,
                                   "velocity_limits.gain_nms_per_rad": limit_gain})
    config = controller.config
    q = Q_START.copy()
    ee = controller.ee_pose(q)
    goal = Pose(ee.position_m + np.array([0.03, 0.0, -0.02]), ee.rotation)
    pull = controller.compute_checked(q, np.zeros(7), goal, 1.0, config.loop_period_s).motion_torque_nm
    dq = 0.3 * pull / np.linalg.norm(pull)
    tick = controller.compute_checked(q, dq, goal, 1.0, config.loop_period_s)
    model = controller.robot.model
    inertia = joint_space_inertia(controller, q)[2]
    alpha_cap = velocity_feedback_bound(config.loop_delay_ticks) / config.stability_gain_margin
    budget = alpha_cap * inertia / config.loop_period_s
    b_effective = np.minimum(np.diag(controller.damping_nms_per_rad), B_INIT_SHARE * budget)
    left = budget - b_effective - field_oracle(controller, q)[3]
    soft = fraction * model.velocityLimit
    beyond = np.abs(dq) > soft
    assert 1 <= beyond.sum() < 7
    gain = limit_gain * beyond
    loaded = gain > left
    scale = min(1.0, float(np.min(left[loaded] / gain[loaded]))) if loaded.any() else 1.0
    caps = (b_effective + left - scale * gain) / b_effective
    expected = max(1.0, float(caps.min()))
    assert expected > 1.05
    assert tick.beta_capped
    assert tick.beta == pytest.approx(expected, rel=1e-9)
    np.testing.assert_allclose(tick.field_damping_torque_nm, -scale * gain * (dq - np.clip(dq, -soft, soft)),
                               rtol=1e-9, atol=1e-12)
