"""The tick's joint-limit field with the loop's stability caps (control/loop_stability.py,
cap 2) against an oracle from pinocchio's mass matrix and the rules as the docstrings
state them, the walls off (the field damping is then the joint-limit field's alone):

    k_J   = Ω (3/δ⁴ − 2/(q_J δ³))                                  eq. (23)'s slope at δ,
    κ_cap = the largest κ ≤ k_J Δt²/m_i with κ ≤ min(κ̂(α_B + α_f(κ)), κ̂(α_cap)) / g − SPRING_SHARE κ_budget,
            α_f(κ) = min(2 ζ √(κ M_ii / m_i), α_cap − α_B)              (found here by a scan),
    τ_JLA = eq. (23) where k_J fits, else Ω/δ_k² (1/δ_k − 1/q_J) + k_c (δ_k − δ), δ_k the root of
            k_c q_J δ⁴ + 2 Ω δ − 3 Ω q_J = 0 beyond δ, or q_J if that is past the zone's edge
            (the field continued from its knee),
    τ_damp = −min(2 ζ √(k M_ii), α_cap m_i/Δt − B_eff) q̇_i,  k the field's slope after the cap,

m_i = 1/(M⁻¹)_ii, α_B = B_eff Δt / m_i with B_eff = min(B_ii, B_INIT_SHARE α_cap m_i / Δt), κ_budget =
min(κ̂(α_B), κ̂(α_cap)) / g; the reported largest |τ_JLA| over the joints."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.loop_stability import (B_INIT_SHARE, SPRING_SHARE, stiffness_bound_table,
                                                            velocity_feedback_bound)
from test_loop_stability import PERIOD_S, Q_START, controller_for

pytestmark = pytest.mark.core


def mass_matrix(controller, q):
    model = controller.robot.model
    mass = pin.crba(model, model.createData(), q)
    return np.triu(mass) + np.triu(mass, 1).T


def field_oracle(controller, q):
    """Per joint: (eq. (23)'s slope, the slope after cap 2, the torque, the damping gain,
    the joint's B_eff) of the joint-limit field at ``q`` (N m/rad, N m, N m s/rad)."""
    config = controller.config
    mass = mass_matrix(controller, q)
    inertia = 1.0 / np.diag(np.linalg.inv(mass))
    period, margin, zeta = config.loop_period_s, config.stability_gain_margin, config.joint_limits.damping_ratio
    alpha_bound = velocity_feedback_bound(config.loop_delay_ticks)
    alpha_cap = alpha_bound / margin
    table = stiffness_bound_table(config.loop_delay_ticks)
    samples = np.linspace(0.0, alpha_bound, table.size)

    def bound(alpha):
        return float(np.interp(alpha, samples, table))

    damping_budget = alpha_cap * inertia / period
    b_effective = np.minimum(np.diag(controller.damping_nms_per_rad), B_INIT_SHARE * damping_budget)
    alpha_b = b_effective * period / inertia
    field = controller.joint_limit_field
    omega = field.gain_omega
    slope, capped, torque, gain = np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7)
    for i in range(7):
        activation = field.activation_distance_rad[i]
        for distance, side in ((q[i] - field.lower_rad[i], 1.0), (field.upper_rad[i] - q[i], -1.0)):
            distance = max(distance, field.saturation_distance_rad)
            if distance > activation:
                continue
            slope[i] = omega * (3.0 / distance ** 4 - 2.0 / (activation * distance ** 3))
            scale = period ** 2 / inertia[i]
            taken = SPRING_SHARE * min(bound(alpha_b[i]), bound(alpha_cap)) / margin

            def fits(kappa, i=i, taken=taken):
                alpha_field = 2.0 * zeta * np.sqrt(kappa * mass[i, i] / inertia[i])
                alpha = alpha_b[i] + min(alpha_field, max(alpha_cap - alpha_b[i], 0.0))
                return kappa <= min(bound(alpha), bound(alpha_cap)) / margin - taken

            kappa = slope[i] * scale
            if fits(kappa):
                capped[i] = slope[i]
                magnitude = omega / distance ** 2 * (1.0 / distance - 1.0 / activation)
            else:
                grid = np.linspace(0.0, kappa, 2001)
                ok = np.array([fits(k) for k in grid])
                low, high = grid[ok].max(), grid[~ok].min()
                for _ in range(60):
                    low, high = ((low + high) / 2, high) if fits((low + high) / 2) else (low, (low + high) / 2)
                capped[i] = low / scale
                roots = np.roots([capped[i] * activation, 0.0, 0.0, 2.0 * omega, -3.0 * omega * activation])
                # the slope falls with δ: one root beyond δ; past the zone's edge the field is
                # linear over the whole zone (the knee at q_J, where the torque is 0)
                knee = [r.real for r in roots if abs(r.imag) < 1e-9 and r.real >= distance]
                assert len(knee) == 1, roots
                knee = min(knee[0], activation)
                magnitude = omega / knee ** 2 * (1.0 / knee - 1.0 / activation) + capped[i] * (knee - distance)
            torque[i] = side * magnitude
            gain[i] = min(2.0 * zeta * np.sqrt(capped[i] * mass[i, i]), damping_budget[i] - b_effective[i])
    return slope, capped, torque, gain, b_effective


def walls_off(d=1):
    return controller_for(d, **{f"walls.{w}.enabled": False for w in ("C1", "C2", "C3")})


CASES = [(joint, side, distance) for joint in range(7) for side, distance in
         (("upper", 0.19), ("upper", 0.1), ("lower", 0.06), ("upper", 0.03))]


@pytest.mark.parametrize("d", [1, 3])
@pytest.mark.parametrize("joint, side, distance", CASES)
def test_the_capped_field_torque_and_damping_match_the_oracle(d, joint, side, distance):
    controller = walls_off(d)
    limits = controller.joint_limit_field
    q = Q_START.copy()
    q[joint] = limits.upper_rad[joint] - distance if side == "upper" else limits.lower_rad[joint] + distance
    dq = np.linspace(-0.2, 0.25, 7)
    tick = controller.compute_checked(q, dq, controller.ee_pose(q), 1.0, PERIOD_S)
    slope, capped, torque, gain, _ = field_oracle(controller, q)
    assert slope[joint] > 0.0 and np.count_nonzero(slope) == 1
    np.testing.assert_allclose(tick.joint_limit_torque_nm, torque, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(tick.field_damping_torque_nm, -gain * dq, rtol=1e-6, atol=1e-12)
    assert tick.max_jla_torque_nm == pytest.approx(abs(torque[joint]), rel=1e-6)
    assert np.sign(tick.joint_limit_torque_nm[joint]) == (-1.0 if side == "upper" else 1.0)


def test_the_cases_cover_both_regimes_and_small_torques():
    """The cases above hold fields whose own slope fits and fields the cap binds, on every
    joint, and torques below 1 N m (0.19 rad: about 0.18 N m)."""
    regimes = {True: set(), False: set()}
    small = set()
    for d in (1, 3):
        controller = walls_off(d)
        limits = controller.joint_limit_field
        for joint, side, distance in CASES:
            q = Q_START.copy()
            q[joint] = limits.upper_rad[joint] - distance if side == "upper" else limits.lower_rad[joint] + distance
            slope, capped, torque, _, _ = field_oracle(controller, q)
            regimes[bool(capped[joint] < slope[joint])].add(joint)
            if abs(torque[joint]) < 1.0:
                small.add(joint)
    assert regimes[True] == regimes[False] == small == set(range(7))


def test_outside_every_zone_no_field_and_no_largest_torque():
    controller = walls_off()
    q = Q_START.copy()
    tick = controller.compute_checked(q, np.full(7, 0.1), controller.ee_pose(q), 1.0, PERIOD_S)
    assert not field_oracle(controller, q)[0].any()
    assert tick.max_jla_torque_nm == 0.0
    assert not tick.joint_limit_torque_nm.any() and not tick.field_damping_torque_nm.any()


@pytest.mark.parametrize("period_s", [0.005, 0.01])
def test_a_field_gentler_than_one_nm_per_rad_is_capped_too(period_s):
    """Ω = 0.001 N m rad², three ticks of delay and a 5 or 10 ms loop: 0.19 rad from its
    limit A7's field has a slope below 1 N m/rad, yet more than the joint's budget allows
    (κ grows with Δt²). At 10 ms even the zone's edge is too steep: the field is linear
    from there, k_c (q_J − δ)."""
    controller = controller_for(3, **{f"walls.{w}.enabled": False for w in ("C1", "C2", "C3")},
                                **{"joint_limits.gain": 0.001, "loop_period_s": period_s})
    q = Q_START.copy()
    limit = controller.joint_limit_field
    q[6] = limit.upper_rad[6] - 0.19
    dq = np.full(7, 0.1)
    tick = controller.compute_checked(q, dq, controller.ee_pose(q), 1.0, period_s)
    slope, capped, torque, gain, _ = field_oracle(controller, q)
    assert 0.0 < capped[6] < 0.95 * slope[6] < 1.0
    if period_s == 0.01:
        assert torque[6] == pytest.approx(-capped[6] * (limit.activation_distance_rad[6] - 0.19), rel=1e-12)
    np.testing.assert_allclose(tick.joint_limit_torque_nm, torque, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(tick.field_damping_torque_nm, -gain * dq, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("distance", [0.19, 0.17])
def test_beta_keeps_within_what_the_field_damping_leaves_of_the_budget(distance):
    """β's stability cap (control/loop_stability.py, cap 5) is what each joint's damping budget
    leaves after B_eff and the field's damping: β ≤ min_i (α_cap m_i/Δt − g_i) / B_eff,i. A7
    just inside its zone (its field damping below what is left) and the spring pulling hard
    with the arm moving along: eq. (15) wants more, β is held at the cap A7 sets."""
    from energy_aware_controller.model.pose import Pose

    controller = walls_off()
    config = controller.config
    q = Q_START.copy()
    q[6] = controller.joint_limit_field.upper_rad[6] - distance
    ee = controller.ee_pose(q)
    goal = Pose(ee.position_m + np.array([0.03, 0.0, -0.02]), ee.rotation)
    pull = controller.compute_checked(q, np.zeros(7), goal, 1.0, PERIOD_S).motion_torque_nm
    dq = 0.3 * pull / np.linalg.norm(pull)
    tick = controller.compute_checked(q, dq, goal, 1.0, PERIOD_S)
    _, _, _, gain, b_effective = field_oracle(controller, q)
    inertia = 1.0 / np.diag(np.linalg.inv(mass_matrix(controller, q)))
    alpha_cap = velocity_feedback_bound(config.loop_delay_ticks) / config.stability_gain_margin
    budget = alpha_cap * inertia / config.loop_period_s
    assert 0.0 < gain[6] < budget[6] - b_effective[6]
    caps = (budget - gain) / b_effective
    assert np.argmin(caps) == 6 and caps.min() > 1.0
    assert tick.beta_capped
    assert tick.beta == pytest.approx(caps.min(), rel=1e-9)
    np.testing.assert_allclose(tick.damping_torque_nm, tick.beta * b_effective * dq, rtol=1e-9, atol=1e-15)
    # after a tick with β = 2.5 the power cap's rate limit would let β fall by only
    # power_cap_rate_per_s Δt: the stability cap holds it at the cap at once
    assert caps.min() < 2.0 - 0.1
    after = controller.compute_checked(q, dq, goal, 1.0, PERIOD_S, last_scales=np.array([1.0, 1.0, 2.5]))
    assert after.beta == pytest.approx(caps.min(), rel=1e-9)
