"""Energy scaling (eqs. 10, 12) and damping injection (eqs. 13–15) on the iiwa 7."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.control.damping_injection import damping_scaling_factor, motion_power_w
from energy_aware_controller.control.energy_scaling import energy_scaling_factor, kinetic_energy_j
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_URDF, power_capped_state, random_configuration

pytestmark = pytest.mark.core

NO_WALLS = {"walls.names": [], "points.names": [], "joint_limits.enabled": False}


@pytest.fixture(scope="module")
def controller():
    """The paper's law (eqs. 10-15), without the loop's stability caps."""
    return EnergyAwareController.from_parameters({**NO_WALLS, "stability_caps": False}, urdf_path=IIWA_URDF)


def random_goal(rng, controller, q):
    ee = controller.ee_pose(q)
    return Pose(ee.position_m + rng.normal(size=3) * 0.3, pin.exp3(rng.normal(size=3) * 0.8) @ ee.rotation)


def test_lambda_bounds_and_energy_cap(controller):
    rng = np.random.default_rng(1)
    lower, upper = controller.robot.limits.lower_rad, controller.robot.limits.upper_rad
    active = inactive = 0
    for _ in range(300):
        q = random_configuration(rng, lower, upper)
        dq = rng.normal(size=7) * rng.choice([0.0, 0.1, 1.0, 3.0])
        goal = random_goal(rng, controller, q) if rng.random() < 0.8 else controller.ee_pose(q)
        tick = controller.compute(q, dq, goal)
        assert 0.0 <= tick.lam <= 1.0
        assert tick.e_total_j == pytest.approx(tick.t_kinetic_j + tick.u_spring_j)
        if tick.e_total_j > tick.e_max_j:
            active += 1
            if tick.t_kinetic_j <= tick.e_max_j:
                assert tick.stored_energy_j == pytest.approx(tick.e_max_j, rel=1e-9)
            elif tick.u_spring_j > 0.0:
                assert tick.lam == 0.0  # kinetic energy alone beyond E_max: no spring at all
            # the controller adds no energy beyond E_max: only T (not its own) can exceed it
            assert tick.lam * tick.u_spring_j <= max(tick.e_max_j - tick.t_kinetic_j, 0.0) + 1e-9
        else:
            inactive += 1
            assert tick.lam == 1.0
    assert active > 50 and inactive > 20


def test_lambda_scales_the_motion_torque(controller):
    q = np.array([0.0, 0.5, 0.0, -1.4, 0.0, 0.8, 0.0])
    ee = controller.ee_pose(q)
    far = Pose(ee.position_m + [0.0, 0.2, 0.0], ee.rotation)
    full = EnergyAwareController.from_parameters({**NO_WALLS, "energy_limit_j": 1e3, "stability_caps": False},
                                                 urdf_path=IIWA_URDF) \
        .compute(q, np.zeros(7), far)
    scaled = controller.compute(q, np.zeros(7), far)
    # ½ 2000 0.2² = 40 J > 2 J: λ = 2/40
    assert scaled.u_spring_j == pytest.approx(40.0, rel=1e-9)
    assert scaled.lam == pytest.approx(0.05, rel=1e-9)
    np.testing.assert_allclose(scaled.motion_torque_nm, 0.05 * full.motion_torque_nm, rtol=1e-9)


def test_kinetic_energy_matches_mass_matrix(controller):
    rng = np.random.default_rng(5)
    model = controller.robot.model
    data = model.createData()
    for _ in range(10):
        q, dq = rng.uniform(-2, 2, 7), rng.normal(size=7)
        tick = controller.compute(q, dq, controller.ee_pose(q))
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        assert tick.t_kinetic_j == pytest.approx(kinetic_energy_j(mass, dq), rel=1e-10)


def test_scaling_factor_edge_cases():
    assert energy_scaling_factor(0.5, 1.0, 2.0) == 1.0
    assert energy_scaling_factor(1.0, 4.0, 2.0) == pytest.approx(0.25)
    assert energy_scaling_factor(3.0, 4.0, 2.0) == 0.0
    assert energy_scaling_factor(3.0, 0.0, 2.0) == 1.0


def test_beta_caps_power_at_p_max(controller):
    rng = np.random.default_rng(2)
    lower, upper = controller.robot.limits.lower_rad, controller.robot.limits.upper_rad
    capped = 0
    for _ in range(300):
        q = random_configuration(rng, lower, upper)
        goal = random_goal(rng, controller, q)
        # move mostly along the spring's pull (positive spring power), sometimes at random
        pull = controller.compute(q, np.zeros(7), goal).motion_torque_nm
        dq = rng.uniform(0.0, 0.5) * pull / max(np.linalg.norm(pull), 1e-9) + rng.normal(size=7) * 0.02
        tick = controller.compute(q, dq, goal)
        assert tick.beta >= 1.0
        b = controller.damping_nms_per_rad
        assert tick.p_motion_w == pytest.approx(motion_power_w(tick.motion_torque_nm, b, dq), rel=1e-9, abs=1e-12)
        resulting_power = float((tick.motion_torque_nm - tick.damping_torque_nm) @ dq)
        if tick.p_motion_w > tick.p_max_w:
            capped += 1
            assert resulting_power == pytest.approx(tick.p_max_w, rel=1e-9)
        else:
            assert tick.beta == 1.0
            np.testing.assert_allclose(tick.damping_torque_nm, b @ dq, rtol=1e-12)
    assert capped > 30


def test_beta_finite_at_rest_and_full_matrix_damping():
    b = np.array([[5.0, 1.0], [1.0, 4.0]])
    assert damping_scaling_factor(np.array([3.0, 1.0]), b, np.zeros(2), 0.5) == 1.0
    assert damping_scaling_factor(np.array([3.0, 1.0]), b, np.array([1e-9, 0.0]), 0.5) == 1.0
    dq = np.array([0.4, -0.1])
    torque = np.array([30.0, 2.0])
    beta = damping_scaling_factor(torque, b, dq, 0.5)
    assert (torque - beta * b @ dq) @ dq == pytest.approx(0.5)


@pytest.mark.parametrize("damping", [5.0, 0.02])
def test_beta_stays_within_each_joints_stability_budget(controller, damping):
    """With the caps, every joint's damping gain β B_eff,ii satisfies b Δt / m_i ≤ α_cap(d)
    (m_i = 1 / (M⁻¹)_ii from pinocchio's M with the rotor inertia); where eq. (15) wanted
    more, β is held and the motion torque gives way: the power is still P_max."""
    from energy_aware_controller.control.loop_stability import velocity_feedback_bound

    capped_controller = EnergyAwareController.from_parameters({**NO_WALLS, "damping_nms_per_rad": [damping]},
                                                              urdf_path=IIWA_URDF)
    config = capped_controller.config
    alpha_cap = velocity_feedback_bound(config.loop_delay_ticks) / config.stability_gain_margin
    model = capped_controller.robot.model
    rng = np.random.default_rng(9)
    lower, upper = controller.robot.limits.lower_rad, controller.robot.limits.upper_rad
    capped = above_one = 0
    for _ in range(200):
        q = random_configuration(rng, lower, upper)
        goal = random_goal(rng, controller, q)
        pull = controller.compute(q, np.zeros(7), goal).motion_torque_nm
        dq = rng.uniform(0.0, 0.5) * pull / max(np.linalg.norm(pull), 1e-9) + 1e-3
        limited = capped_controller.compute_checked(q, dq, goal, 1.0, control_period_s=0.001)
        mass = pin.crba(model, model.createData(), q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        inertia = 1.0 / np.diag(np.linalg.inv(mass))
        gain = limited.damping_torque_nm / dq       # B is diagonal here: β B_eff,ii
        assert np.all(gain * 0.001 / inertia <= alpha_cap * (1 + 1e-9))
        power = float((limited.motion_torque_nm - limited.damping_torque_nm) @ dq)
        assert power <= limited.p_max_w * (1 + 1e-9)
        if limited.beta_capped:  # the motion torque gives way instead: the power is still P_max
            assert power == pytest.approx(limited.p_max_w, rel=1e-9)
        capped += limited.beta_capped
        above_one += limited.beta > 1.0
    assert capped > 0
    if damping < 1.0:  # a light B leaves β room above 1 within the budget
        assert above_one > 0


@pytest.mark.parametrize("rate_per_s", [20.0, 100.0])
def test_beta_and_the_motion_scale_move_at_most_the_power_cap_rate_per_tick(rate_per_s):
    """power_cap_rate_per_s: from β = 1 and s = 1 the next tick moves each by at most
    rate · Δt towards eq. (15)'s values, and reaches them when they are within reach."""
    controller = EnergyAwareController.from_parameters({**NO_WALLS, "power_cap_rate_per_s": rate_per_s},
                                                       urdf_path=IIWA_URDF)
    q, dq, goal = power_capped_state(controller)
    free = controller.compute_checked(q, dq, goal, 1.0)  # no last tick: eq. (15) and the cap at once
    assert free.beta > 1.0 + 0.05 and free.motion_scale < 1.0 - 0.05
    step = rate_per_s * controller.config.loop_period_s
    limited = controller.compute_checked(q, dq, goal, 1.0, last_scales=np.array([1.0, 1.0, 1.0]))
    assert limited.beta == pytest.approx(1.0 + step, abs=1e-12)
    assert limited.motion_scale == pytest.approx(1.0 - step, abs=1e-12)
    near = controller.compute_checked(q, dq, goal, 1.0, last_scales=np.array([1.0, free.motion_scale + 0.5 * step,
                                                                              free.beta - 0.5 * step]))
    assert near.beta == pytest.approx(free.beta, abs=1e-12)
    assert near.motion_scale == pytest.approx(free.motion_scale, abs=1e-12)


def test_zero_power_cap_rate_is_the_papers_power_cap_at_once():
    controller = EnergyAwareController.from_parameters({**NO_WALLS, "power_cap_rate_per_s": 0.0,
                                                        "scale_rise_per_s": 0.0}, urdf_path=IIWA_URDF)
    q, dq, goal = power_capped_state(controller)
    free = controller.compute_checked(q, dq, goal, 1.0)
    after = controller.compute_checked(q, dq, goal, 1.0, last_scales=np.array([1.0, 1.0, 1.0]))
    assert (after.beta, after.motion_scale) == (free.beta, free.motion_scale)


def test_zero_rise_rate_lets_lambda_and_the_motion_scale_rise_at_once():
    """scale_rise_per_s = 0 (with power_cap_rate_per_s = 0) is the paper's law: after a
    tick with half the λ and half the motion scale, both are this tick's eq. (12)/(15) values."""
    controller = EnergyAwareController.from_parameters({**NO_WALLS, "power_cap_rate_per_s": 0.0,
                                                        "scale_rise_per_s": 0.0}, urdf_path=IIWA_URDF)
    q, dq, goal = power_capped_state(controller)
    free = controller.compute_checked(q, dq, goal, 1.0)
    assert 0.0 < free.motion_scale < 1.0
    after = controller.compute_checked(q, dq, goal, 1.0, last_scales=np.array([0.5 * free.lam,
                                                                               0.5 * free.motion_scale, 1.0]))
    assert (after.lam, after.beta, after.motion_scale) == (free.lam, free.beta, free.motion_scale)
