"""The loop's stability bounds (control/loop_stability.py) and the caps of the assembled tick.

Oracles: the roots of the delayed loop's characteristic polynomial (for the closed-form
bounds), and the eigenvalues of the discrete closed loop linearised from the tick itself
by finite differences — per joint (the joint's own damping and stiffness against its
inertia) and for the whole arm (every coupling, M from pinocchio with the rotor inertia) —
at random configurations and where each cap binds, for a delay of 0, 1, 2 and 3 ticks.
"""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.control.loop_stability import (spectral_radius, stiffness_bound, stiffness_bound_table,
                                                            velocity_feedback_bound)
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

PERIOD_S = 0.001
DELAYS = (0, 1, 2, 3)


@pytest.mark.parametrize("d", DELAYS)
def test_the_velocity_feedback_bound_is_where_the_roots_leave_the_unit_circle(d):
    bound = velocity_feedback_bound(d)
    assert spectral_radius(bound * 0.999, 0.0, d) < 1.0 < spectral_radius(bound * 1.001, 0.0, d)
    assert bound == pytest.approx({0: 2.0, 1: 1.0, 2: 0.618034, 3: 0.445042}[d], abs=1e-6)


@pytest.mark.parametrize("d", DELAYS)
def test_the_stiffness_bound_is_where_the_roots_leave_the_unit_circle(d):
    for fraction in (0.1, 0.3, 0.5, 0.7, 0.9):
        alpha = fraction * velocity_feedback_bound(d)
        kappa = stiffness_bound(alpha, d)
        assert kappa > 0.0
        assert spectral_radius(alpha, 0.98 * kappa, d) < 1.0 < spectral_radius(alpha, 1.02 * kappa, d)
    # a delayed, undamped spring is never stable
    if d > 0:
        assert stiffness_bound(0.0, d) == 0.0 and spectral_radius(0.0, 1e-3, d) > 1.0
    table = stiffness_bound_table(d)
    alphas = np.linspace(0.0, velocity_feedback_bound(d), table.size)
    np.testing.assert_allclose(table, [stiffness_bound(a, d) for a in alphas], atol=1e-9)


# ---------------------------------------------------------------------- the assembled tick
def controller_for(d: int, **overrides) -> EnergyAwareController:
    # gravity and Coriolis compensation off (they cancel the plant's own terms, not part of the
    # feedback studied here) and no rate limit (a nonlinearity the linearisation cannot see)
    return EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        "loop_delay_ticks": d, "compensate_gravity": False, "compensate_coriolis": False,
        "torque_rate_limit_nm_per_s": 0.0, **overrides}, urdf_path=IIWA_URDF)


def linearised_gains(controller, q, dq, goal, step=1e-6, without_motion=False):
    """(stiffness K = −∂τ/∂q, damping D = −∂τ/∂q̇) of the tick's command, central differences;
    ``without_motion``: of the command less the motion torque (see test_beta_at_its_cap_is_stable)."""
    def command(q_, dq_):
        tick = controller.compute_checked(q_, dq_, goal, 1.0, PERIOD_S)
        return tick.torque_nm - tick.motion_torque_nm if without_motion else tick.torque_nm

    n = q.size
    stiffness, damping = np.empty((n, n)), np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = step
        stiffness[:, j] = -(command(q + e, dq) - command(q - e, dq)) / (2 * step)
        damping[:, j] = -(command(q, dq + e) - command(q, dq - e)) / (2 * step)
    return stiffness, damping


def mass_matrix(controller, q):
    model = controller.robot.model
    mass = pin.crba(model, model.createData(), q)
    return np.triu(mass) + np.triu(mass, 1).T


def joint_spectral_radii(controller, q, stiffness, damping, d):
    """Per joint: the radius of z^d (z − 1)² + α (z − 1) + κ z with the joint's own gains."""
    inertia = 1.0 / np.diag(np.linalg.inv(mass_matrix(controller, q)))
    radii = []
    for i in range(q.size):
        alpha = damping[i, i] * PERIOD_S / inertia[i]
        kappa = max(stiffness[i, i], 0.0) * PERIOD_S ** 2 / inertia[i]
        radii.append(spectral_radius(alpha, kappa, d))
    return np.array(radii)


def arm_eigenvalues(controller, q, stiffness, damping, d):
    """Eigenvalues of the whole arm's linearised loop: v⁺ = v − Δt M⁻¹ (K x[k−d] + D v[k−d]),
    x⁺ = x + Δt v⁺, with the state holding d past positions and velocities."""
    n = q.size
    gain = PERIOD_S * np.linalg.solve(mass_matrix(controller, q), np.hstack((stiffness, damping)))
    size = 2 * n * (d + 1)                      # [x_k, v_k, x_{k-1}, v_{k-1}, ...]
    a = np.zeros((size, size))
    x, v = slice(0, n), slice(n, 2 * n)
    oldest = slice(2 * n * d, 2 * n * (d + 1))
    a[v, v] = np.eye(n)
    a[v, oldest] -= gain
    a[x, :] = PERIOD_S * a[v, :]
    a[x, x] += np.eye(n)
    for k in range(1, d + 1):
        a[2 * n * k:2 * n * (k + 1), 2 * n * (k - 1):2 * n * k] = np.eye(2 * n)
    return np.linalg.eigvals(a)


def saturated(controller, q, dq, goal):
    return bool(controller.compute_checked(q, dq, goal, 1.0, PERIOD_S).saturated_joints.any())


def assert_stable(controller, q, dq, goal, d, label, whole_arm=True, without_motion=False):
    """Per joint at (q, q̇, goal); for the whole arm at rest with the goal where the flange
    is, when no wall acts (then the linearised stiffness is the Hessian of the spring's and
    the joint-limit field's potentials, positive semi-definite; a pushing wall's force
    adds the kinematics' curvature, indefinite, and the state is no equilibrium)."""
    tick = controller.compute_checked(q, dq, goal, 1.0, PERIOD_S)
    assert not tick.saturated_joints.any(), f"{label}: saturated, the linearisation does not hold"
    stiffness, damping = linearised_gains(controller, q, dq, goal, without_motion=without_motion)
    radii = joint_spectral_radii(controller, q, stiffness, damping, d)
    assert np.all(radii < 1.0), f"{label}, d={d}: per-joint spectral radii {np.round(radii, 5)}"
    at_rest = controller.ee_pose(q)
    if whole_arm and not controller.compute_checked(q, np.zeros(q.size), at_rest, 1.0, PERIOD_S).wall_contacts:
        stiffness, damping = linearised_gains(controller, q, np.zeros(q.size), at_rest)
        eigenvalues = arm_eigenvalues(controller, q, stiffness, damping, d)
        # the free position of a direction no spring holds (the arm's null space) stays at z = 1,
        # within the finite differences' error
        slow = np.abs(eigenvalues - 1.0) < 1e-3
        moving = eigenvalues[~slow]
        assert np.max(np.abs(moving)) < 1.0, f"{label}, d={d}: arm radius {np.max(np.abs(moving)):.6f}"
        assert np.all(np.abs(eigenvalues[slow]) < 1.0 + 1e-4), f"{label}, d={d}: a slow mode grows"
    return radii, tick


Q_START = np.array([0.0, 0.1, 0.0, -1.5, 0.0, 1.7, 0.0])


@pytest.mark.parametrize("d", DELAYS)
def test_random_configurations_and_goals_are_stable_at_every_delay(d):
    """Random configurations, velocities and goals nearby, where λ = 1 and β = 1 (λ and the
    power cap's β depend on q̇ nonlinearly; β at its cap: test_beta_at_its_cap_is_stable)."""
    controller = controller_for(d)
    rng = np.random.default_rng(100 + d)
    tested = 0
    for case in range(80):
        q = Q_START + rng.normal(scale=0.3, size=7)
        dq = rng.normal(scale=0.05, size=7)
        ee = controller.ee_pose(q)
        goal = Pose(ee.position_m + rng.normal(scale=0.01, size=3), pin.exp3(rng.normal(size=3) * 0.05) @ ee.rotation)
        tick = controller.compute_checked(q, dq, goal, 1.0, PERIOD_S)
        if tick.saturated_joints.any() or tick.lam < 1.0 or tick.beta > 1.0 or tick.beta_capped:
            continue  # the energy and power shaping (eqs. 10-15) are not linear feedback
        assert_stable(controller, q, dq, goal, d, f"case {case}")
        tested += 1
    assert tested >= 15


@pytest.mark.parametrize("d", DELAYS)
@pytest.mark.parametrize("joint", range(7))
def test_each_joint_deep_in_its_limit_field_is_stable(d, joint):
    """The joint-limit field's slope is where the stiffness cap binds: a joint 0.03–0.1 rad
    from its limit (the field's own slope up to ~10⁵ N m/rad); the walls off (A2 near its
    limit puts the arm through them)."""
    controller = controller_for(d, **{f"walls.{w}.enabled": False for w in ("C1", "C2", "C3")})
    upper = controller.robot.limits.upper_rad
    tested = []
    for distance in (0.15, 0.1, 0.08, 0.06, 0.04, 0.03):
        q = Q_START.copy()
        q[joint] = upper[joint] - distance
        goal = controller.ee_pose(q)
        if saturated(controller, q, np.full(7, 1e-3), goal):
            continue  # the field beyond the joint's torque limit: saturation, not a linear loop
        _, tick = assert_stable(controller, q, np.full(7, 1e-3), goal, d, f"A{joint + 1} at {distance} rad")
        assert tick.joint_limit_torque_nm[joint] < 0.0  # pushed away from the upper limit
        tested.append(distance)
    assert min(tested) <= 0.08, f"A{joint + 1}: only {tested} rad tested"


@pytest.mark.parametrize("d", DELAYS)
def test_beta_at_its_cap_is_stable(d):
    """The spring pulling hard and the arm moving with it: β wants more than the budget.
    β is then held at its cap, a linear gain; the motion torque's scaling that keeps the
    power at P_max depends on q̇ nonlinearly (it only acts while the arm moves against the
    power cap) and is left out of the linearisation."""
    controller = controller_for(d)
    rng = np.random.default_rng(7 + d)
    found = 0
    for _ in range(200):
        q = Q_START + rng.normal(scale=0.2, size=7)
        ee = controller.ee_pose(q)
        goal = Pose(ee.position_m + rng.normal(scale=0.02, size=3), ee.rotation)
        pull = controller.compute_checked(q, np.zeros(7), goal, 1.0, PERIOD_S).motion_torque_nm
        dq = rng.uniform(0.02, 0.3) * pull / np.linalg.norm(pull)
        tick = controller.compute_checked(q, dq, goal, 1.0, PERIOD_S)
        if tick.beta_capped and not tick.saturated_joints.any():
            assert_stable(controller, q, dq, goal, d, "beta capped", whole_arm=False, without_motion=True)
            found += 1
        if found == 3:
            break
    assert found, "no state with beta at its cap was found"


def flange_at(controller, x_m, z_m):
    """A configuration with the flange at (x, 0, z), the wrist bent, moving A2 and A4."""
    model = controller.robot.model
    flange = controller.robot.frame_id("link_ee")
    q = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 1.0, 0.0])
    for _ in range(50):
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        position = data.oMf[flange].translation
        error = np.array([position[0] - x_m, position[2] - z_m])
        if np.abs(error).max() < 1e-6:
            return q
        jacobian = pin.computeFrameJacobian(model, data, q, flange, pin.LOCAL_WORLD_ALIGNED)[[0, 2]][:, [1, 3]]
        q[[1, 3]] -= np.linalg.lstsq(jacobian, error, rcond=None)[0]
    raise AssertionError(f"no configuration puts the flange at ({x_m}, 0, {z_m})")


@pytest.mark.parametrize("d", DELAYS)
def test_a_point_close_to_a_wall_is_stable(d):
    """The flange 5-30 mm above wall C3 (z = 0.1): its push and its damping active, and the
    walls' stiffness cap (control/loop_stability.py, cap 6) binding where the push is steep
    (without it, with 3 ticks of delay the loop is stable only down to ~1.5 cm, not at 8 mm)."""
    controller = controller_for(d)
    tested = []
    for height in (0.03, 0.015, 0.008, 0.005):
        q = flange_at(controller, 0.35, 0.1 + height)
        tick = controller.compute_checked(q, np.full(7, 1e-3), controller.ee_pose(q), 1.0, PERIOD_S)
        assert any(c.wall == "C3" and c.point == "flange" for c in tick.wall_contacts), f"C3 not active at {height}"
        if tick.saturated_joints.any():
            continue
        assert_stable(controller, q, np.full(7, 1e-3), controller.ee_pose(q), d, f"flange {height} m from C3")
        tested.append(height)
    assert min(tested, default=1.0) <= 0.008, f"only {tested} m tested"


@pytest.mark.parametrize("d", DELAYS)
@pytest.mark.parametrize("time_constant_s", [0.02, 1e-4])
def test_the_approach_braking_is_stable(d, time_constant_s):
    """The flange 15 cm above C3 (outside its zone) falling slightly faster than the
    approach braking allows: the braking's gain (m/τ along the push) shares each joint's
    budget with the other field damping. With τ = 0.1 ms its raw gain is far beyond every
    bound (see the next case), and the budget scales it into the stable range."""
    controller = controller_for(d, **{"wall_approach.time_constant_s": time_constant_s})
    q = flange_at(controller, 0.4, 0.25)
    model = controller.robot.model
    row = pin.computeFrameJacobian(model, model.createData(), q, controller.robot.frame_id("link_ee"),
                                   pin.LOCAL_WORLD_ALIGNED)[2]
    allowed = np.sqrt(2.0 * controller.config.wall_approach_deceleration_m_per_s2 * (0.15 - 0.005))
    dq = -row / (row @ row) * (allowed + 0.02)  # 2 cm/s too fast: braked, far from saturating
    tick = controller.compute_checked(q, dq, controller.ee_pose(q), 1.0, PERIOD_S)
    assert tick.braking_pairs >= 1 and not tick.wall_contacts
    assert_stable(controller, q, dq, controller.ee_pose(q), d, "approach braking", whole_arm=False)


def test_without_the_caps_a_stiff_approach_braking_is_unstable():
    """The check can fail: the same fall with τ = 0.1 ms and the caps off."""
    controller = controller_for(1, stability_caps=False, **{"wall_approach.time_constant_s": 1e-4})
    q = flange_at(controller, 0.4, 0.25)
    model = controller.robot.model
    row = pin.computeFrameJacobian(model, model.createData(), q, controller.robot.frame_id("link_ee"),
                                   pin.LOCAL_WORLD_ALIGNED)[2]
    dq = -row / (row @ row) * 1.2
    assert controller.compute_checked(q, dq, controller.ee_pose(q), 1.0, PERIOD_S).braking_pairs >= 1
    stiffness, damping = linearised_gains(controller, q, dq, controller.ee_pose(q))
    assert joint_spectral_radii(controller, q, stiffness, damping, 1).max() > 1.0


def test_without_the_caps_the_paper_law_is_unstable_with_a_delay():
    """The check can fail: the paper's gains (B_init = 5 on a wrist of ~1.3e-3 kg m² with the
    rotor inertia) are beyond the bound once the loop is delayed."""
    controller = controller_for(1, stability_caps=False)
    q = Q_START.copy()
    goal = controller.ee_pose(q)
    stiffness, damping = linearised_gains(controller, q, np.full(7, 1e-3), goal)
    radii = joint_spectral_radii(controller, q, stiffness, damping, 1)
    assert radii.max() > 1.0
