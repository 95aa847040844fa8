"""Oracles for the assembled tick (eq. 2), independent of the code under test.

The pieces of eq. (2) are tested one by one elsewhere; here the whole tick (and the
control loop around it) is checked against quantities computed from pinocchio and the
paper's closed forms, at random configurations and random goal orientations:

* τ_Motion = −∂U/∂q: the tick's motion torque against central differences of the
  tick's own U, and U against eq. (11) in matrix form on pinocchio's relative pose
  (anisotropic, coupled stiffness; λ < 1 too);
* the damping and compensation terms: command = C(q, q̇) q̇ + g(q) − β B q̇ with
  pinocchio's non-linear effects, and the resulting power equal to P_max;
* the walls (−τ_CC): the command near each wall is Σ J_pointᵀ (σ(d) l d n) with d, n
  and J from pinocchio, and moves the point away (τ · ∂d/∂q > 0);
* the joint limits (+τ_JLA): eq. (23) near each limit of each joint, pointing back.
"""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.control.control_loop import ControlLoop
from energy_aware_controller.model.pose import Pose
from energy_aware_controller.model.so3 import skew
from energy_aware_controller.control.spatial_spring import co_stiffness
from energy_aware_controller.control.wall_potential import push_stiffness_n_per_m
from helpers import IIWA_CONFIG, IIWA_URDF, REPO, random_spd

pytestmark = pytest.mark.core

POINT_LINKS = {"link_2": "link_2", "link_3": "link_3", "link_4": "link_4", "link_5": "link_5",
               "link_6": "link_6", "link_7": "link_7", "flange": "link_ee"}
WALLS = ("C1", "C2", "C3")
# wall planes of config/iiwa7.yaml: (axis index, plane coordinate, allowed direction sign)
WALL_PLANES = {"C1": (0, 0.5, -1.0), "C2": (2, 0.9, -1.0), "C3": (2, 0.1, 1.0)}
# rectangle extents (x, y) of C2 and C3 and (y, z) of C1
WALL_EXTENTS = {"C1": ((1, -1.0, 1.0), (2, 0.0, 0.9)), "C2": ((0, -1.0, 0.5), (1, -1.0, 1.0)),
                "C3": ((0, -1.0, 0.5), (1, -1.0, 1.0))}
ACTIVATION_M, WALL_STIFFNESS_N_PER_M, GAMMA, SATURATION_M = 0.05, 10.0, 2.0, 0.005
# the paper's law: no stability caps (control/loop_stability.py, tested in test_loop_stability.py)
# and no rotor inertia (pinocchio's URDF model here has none)
PAPER = {"stability_caps": False, "rotor_inertia_kgm2": [0.0], "scale_rise_per_s": 0.0,
         "goal_filter_time_constant_s": 0.0, "power_cap_rate_per_s": 0.0, "motion_torque_rise_nm_per_s": 0.0,
         "wall_approach.deceleration_m_per_s2": 0.0}
NO_FIELDS = {**PAPER, "joint_limits.enabled": False, "walls.C1.enabled": False, "walls.C2.enabled": False,
             "walls.C3.enabled": False, "torque_limits_nm": [1e6] * 7, "torque_rate_limit_nm_per_s": 0.0,
             "stiffness_ramp_s": 0.0}


def random_stiffness(rng):
    """Anisotropic K_t, K_r and a coupling K_c small enough to keep K positive definite."""
    k_t = random_spd(rng, 400.0, anisotropy=4.0)
    k_r = random_spd(rng, 20.0, anisotropy=4.0)
    coupling = rng.normal(size=(3, 3)) * 4.0
    k_c = coupling + coupling.T
    return k_t, k_r, k_c


def stiffness_overrides(k_t, k_r, k_c):
    return {"stiffness.translational_n_per_m": k_t.ravel().tolist(),
            "stiffness.rotational_nm_per_rad": k_r.ravel().tolist(),
            "stiffness.coupling_n_per_rad": k_c.ravel().tolist()}


class Model:
    """pinocchio's view of the arm: the independent side of every oracle here."""

    def __init__(self):
        self.model = pin.buildModelFromUrdf(str(REPO / "urdf" / "iiwa7.urdf"))
        self.data = self.model.createData()
        self.ee = self.model.getFrameId("link_ee")

    def ee_pose(self, q):
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.ee].copy()

    def point_position(self, q, link):
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.model.getFrameId(link)].translation.copy()

    def point_jacobian(self, q, link):
        """Linear velocity of the link frame's origin in world axes (3 × n)."""
        frame = self.model.getFrameId(link)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, frame, pin.LOCAL_WORLD_ALIGNED)[:3].copy()

    def nonlinear_effects(self, q, dq):
        return pin.nonLinearEffects(self.model, self.data, q, dq).copy()

    def gravity(self, q):
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()


@pytest.fixture(scope="module")
def arm():
    return Model()


def reference_energy(k_t, k_r, k_c, relative: pin.SE3) -> float:
    """Eq. (11) in matrix form, plus tr(G_r) so that U = 0 at the goal (docs/design.md §2)."""
    g_t, g_r, g_c = co_stiffness(k_t), co_stiffness(k_r), co_stiffness(k_c)
    r, p_hat = relative.rotation, skew(relative.translation)
    return (np.trace(g_r) - np.trace(g_r @ r) - 0.25 * np.trace(p_hat @ g_t @ p_hat)
            - 0.25 * np.trace(p_hat @ r @ g_t @ r.T @ p_hat) + np.trace(g_c @ r.T @ p_hat))


def random_goal(rng, arm, q):
    """A goal 0.1–0.3 m away in a random direction, turned by a random rotation of up to ~2 rad."""
    ee = arm.ee_pose(q)
    offset = rng.normal(size=3)
    offset *= rng.uniform(0.1, 0.3) / np.linalg.norm(offset)
    axis = rng.normal(size=3)
    axis *= rng.uniform(0.3, 2.0) / np.linalg.norm(axis)
    return pin.SE3(pin.exp3(axis) @ ee.rotation, ee.translation + offset)


def central_gradient(function, q0, step=1e-6):
    return np.array([(function(q0 + step * e) - function(q0 - step * e)) / (2.0 * step) for e in np.eye(len(q0))])


@pytest.mark.parametrize("dynamics", ["auto", "pinocchio"])
@pytest.mark.parametrize("seed", range(6))
def test_tick_motion_torque_is_minus_the_gradient_of_the_ticks_energy(arm, dynamics, seed):
    """At a random q, a random goal pose and random anisotropic coupled stiffness, the
    tick's τ_Motion equals −∂U/∂q of the tick's own U (central differences), U is eq.
    (11) on pinocchio's H^d_7, and with U > E_max the motion torque is λ times it with
    λ = E_max / U (T = 0 at rest, eq. 12)."""
    rng = np.random.default_rng(300 + seed)
    k_t, k_r, k_c = random_stiffness(rng)
    base = {**NO_FIELDS, **stiffness_overrides(k_t, k_r, k_c), "compensate_gravity": False,
            "compensate_coriolis": False}
    unscaled = EnergyAwareController(
        EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**base, "energy_limit_j": 1000.0},
                                        urdf_path=IIWA_URDF).config,
        dynamics=dynamics, urdf_path=IIWA_URDF)
    lower, upper = unscaled.robot.limits.lower_rad, unscaled.robot.limits.upper_rad
    q0 = rng.uniform(lower + 0.3, upper - 0.3)
    goal_se3 = random_goal(rng, arm, q0)
    goal = Pose(goal_se3.translation, goal_se3.rotation)
    zero = np.zeros(7)

    def tick_energy(q):
        return unscaled.compute(q, zero, goal).u_spring_j

    tick = unscaled.compute(q0, zero, goal)
    energy = tick.u_spring_j
    assert energy == pytest.approx(reference_energy(k_t, k_r, k_c, goal_se3.inverse() * arm.ee_pose(q0)),
                                   rel=1e-9)
    assert 1.0 < energy < 1000.0 and tick.lam == 1.0
    gradient = central_gradient(tick_energy, q0)
    error = np.linalg.norm(tick.motion_torque_nm + gradient) / np.linalg.norm(gradient)
    assert error < 1e-5, f"tick motion torque {tick.motion_torque_nm} vs -dU/dq {-gradient}"
    # the command is the motion torque alone here (at rest, no fields, no compensation)
    np.testing.assert_allclose(tick.torque_nm, -gradient, rtol=1e-5, atol=1e-5 * np.abs(gradient).max())

    e_max = 0.25 * energy
    scaled = EnergyAwareController(
        EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**base, "energy_limit_j": e_max},
                                        urdf_path=IIWA_URDF).config,
        dynamics=dynamics, urdf_path=IIWA_URDF).compute(q0, zero, goal)
    assert scaled.lam == pytest.approx(e_max / energy, rel=1e-9)
    np.testing.assert_allclose(scaled.motion_torque_nm, -(e_max / energy) * gradient, rtol=1e-5,
                               atol=1e-5 * np.abs(gradient).max())


@pytest.mark.parametrize("seed", range(3))
def test_control_loop_command_is_minus_the_energy_gradient(arm, seed):
    """The same oracle through the control loop (goal holding, ramp, shaping): once the
    goal is set, the loop's command at rest is −∂U/∂q with U from eq. (11)."""
    rng = np.random.default_rng(400 + seed)
    k_t, k_r, k_c = random_stiffness(rng)
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**PAPER,
        **NO_FIELDS, **stiffness_overrides(k_t, k_r, k_c), "compensate_gravity": False,
        "compensate_coriolis": False, "energy_limit_j": 1000.0}, urdf_path=IIWA_URDF)
    lower, upper = controller.robot.limits.lower_rad, controller.robot.limits.upper_rad
    q0 = rng.uniform(lower + 0.3, upper - 0.3)
    goal_se3 = random_goal(rng, arm, q0)
    loop = ControlLoop(controller)
    loop.step(q0, np.zeros(7), 0.0)
    loop.set_goal(Pose(goal_se3.translation, goal_se3.rotation))
    command = loop.step(q0, np.zeros(7), 0.001).torque_nm
    gradient = central_gradient(lambda q: reference_energy(k_t, k_r, k_c, goal_se3.inverse() * arm.ee_pose(q)),
                                q0)
    assert np.linalg.norm(command + gradient) / np.linalg.norm(gradient) < 1e-5


@pytest.mark.parametrize("dynamics", ["auto", "pinocchio"])
def test_damping_coriolis_and_gravity_signs(arm, dynamics):
    """At the goal (no spring), away from walls and limits: command = C(q, q̇) q̇ + g(q)
    − B q̇ with pinocchio's C q̇ + g (β = 1: the motion has no power). Far from the goal,
    moving along the spring's pull: the power of the command's controller part
    (command − C q̇ − g) is P_max exactly, with β > 1 (eqs. 13–15)."""
    controller = EnergyAwareController(EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**PAPER,
        **NO_FIELDS, "energy_limit_j": 1000.0}, urdf_path=IIWA_URDF).config, dynamics=dynamics, urdf_path=IIWA_URDF)
    damping = controller.damping_nms_per_rad
    rng = np.random.default_rng(5)
    lower, upper = controller.robot.limits.lower_rad, controller.robot.limits.upper_rad
    for _ in range(5):
        q = rng.uniform(lower + 0.3, upper - 0.3)
        dq = rng.normal(scale=0.5, size=7)
        ee = arm.ee_pose(q)
        tick = controller.compute(q, dq, Pose(ee.translation, ee.rotation))
        assert tick.beta == 1.0
        np.testing.assert_allclose(tick.torque_nm, arm.nonlinear_effects(q, dq) - damping @ dq, rtol=1e-9,
                                   atol=1e-9)
        zero_velocity = controller.compute(q, np.zeros(7), Pose(ee.translation, ee.rotation))
        np.testing.assert_allclose(zero_velocity.torque_nm, arm.gravity(q), rtol=1e-9, atol=1e-9)

        goal = random_goal(rng, arm, q)
        pull = controller.compute(q, np.zeros(7), Pose(goal.translation, goal.rotation)).torque_nm - arm.gravity(q)
        dq = 0.05 * pull / np.linalg.norm(pull)  # along the spring: its power exceeds P_max
        tick = controller.compute(q, dq, Pose(goal.translation, goal.rotation))
        controller_part = tick.torque_nm - arm.nonlinear_effects(q, dq)
        assert tick.beta > 1.0
        assert controller_part @ dq == pytest.approx(controller.config.power_limit_w, rel=1e-9)


# -- walls -----------------------------------------------------------------------------------

def wall_distance(wall, position, inside_only=False):
    """Distance of a point to a wall's rectangle of config/iiwa7.yaml: signed (positive on
    the allowed side) where the point projects inside the rectangle, else the Euclidean
    distance to the nearest edge point (or None with ``inside_only``)."""
    axis, plane, sign = WALL_PLANES[wall]
    nearest = np.array(position, dtype=float)
    nearest[axis] = plane
    for index, low, high in WALL_EXTENTS[wall]:
        nearest[index] = min(max(nearest[index], low), high)
    if np.array_equal(np.delete(nearest, axis), np.delete(position, axis)):
        return sign * (position[axis] - plane)
    return None if inside_only else float(np.linalg.norm(position - nearest))


def wall_normal(wall):
    axis, _, sign = WALL_PLANES[wall]
    normal = np.zeros(3)
    normal[axis] = sign
    return normal


def push_n(distance_m):
    """|F| = σ(d) l d of eqs. (17)–(20) with L = l I (the README's closed form), d saturated."""
    d = max(distance_m, SATURATION_M)
    return (1.0 / GAMMA) * (1.0 / d - 1.0 / ACTIVATION_M) ** GAMMA * WALL_STIFFNESS_N_PER_M * d


def expected_wall_torque(arm, q, wall):
    """Σ over the points in the wall's zone of J_pointᵀ |F| n (pinocchio's J and d)."""
    torque = np.zeros(7)
    active = []
    for name, link in POINT_LINKS.items():
        d = wall_distance(wall, arm.point_position(q, link), inside_only=True)
        if d is not None and d <= ACTIVATION_M:
            torque += arm.point_jacobian(q, link).T @ (push_n(d) * wall_normal(wall))
            active.append((name, link, d))
    return torque, active


def configurations_near(arm, wall, rng, lower, upper, band_m, count):
    """Random configurations with exactly one constrained point within ``band_m`` of
    ``wall``, every other point clear of every wall's zone (a seeded search)."""
    found = []
    for _ in range(200000):
        q = rng.uniform(lower + 0.25, upper - 0.25)
        near = []
        clear = True
        for name, link in POINT_LINKS.items():
            position = arm.point_position(q, link)
            for other in WALLS:
                d = wall_distance(other, position)
                if d > ACTIVATION_M + 0.01:
                    continue
                if other == wall and band_m[0] <= d <= band_m[1] \
                        and wall_distance(other, position, inside_only=True) is not None:
                    near.append((name, link, d))
                else:
                    clear = False
        if clear and len(near) == 1:
            found.append((q, near[0]))
            if len(found) == count:
                return found
    raise AssertionError(f"no configuration with a point within {band_m} m of {wall}")


@pytest.fixture(scope="module")
def wall_cases(arm):
    """Per wall: configurations with one point 6–45 mm from it (the zone) and 1–4 mm
    (saturated)."""
    model = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides=PAPER, urdf_path=IIWA_URDF).robot.limits
    rng = np.random.default_rng(17)
    return {wall: configurations_near(arm, wall, rng, model.lower_rad, model.upper_rad, (0.006, 0.045), 3)
            + configurations_near(arm, wall, rng, model.lower_rad, model.upper_rad, (0.001, 0.004), 1)
            for wall in WALLS}


@pytest.mark.parametrize("dynamics", ["auto", "pinocchio"])
@pytest.mark.parametrize("wall", WALLS)
def test_command_near_each_wall_pushes_the_point_away(arm, wall_cases, wall, dynamics):
    """At rest at the goal, joint limits off, gravity compensated: the tick's command
    minus g(q) is the wall field Σ J_pointᵀ σ(d) l d n (d, n, J from pinocchio), and it
    moves the point away from the wall: τ · ∂d/∂q > 0."""
    controller = EnergyAwareController(EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**PAPER,
        "joint_limits.enabled": False, "torque_limits_nm": [1e6] * 7},
        urdf_path=IIWA_URDF).config, dynamics=dynamics, urdf_path=IIWA_URDF)
    for q, (name, link, d) in wall_cases[wall]:
        ee = arm.ee_pose(q)
        tick = controller.compute(q, np.zeros(7), Pose(ee.translation, ee.rotation))
        field = tick.torque_nm - arm.gravity(q)
        expected, active = expected_wall_torque(arm, q, wall)
        assert [a[0] for a in active] == [name]
        np.testing.assert_allclose(field, expected, rtol=1e-7, atol=1e-9, err_msg=f"{wall}, {name} at {d} m")
        distance_gradient = central_gradient(lambda x, link=link: wall_distance(wall, arm.point_position(x, link)), q)
        assert field @ distance_gradient > 0.0, f"{wall}: the command pulls {name} ({d:.4f} m) towards the wall"
        assert tick.min_wall_distance_m == pytest.approx(d, abs=1e-9)


@pytest.mark.parametrize("wall", WALLS)
def test_control_loop_command_near_each_wall_pushes_away(arm, wall_cases, wall):
    """Through the control loop with the iiwa defaults (rate limit, ramp, field damping,
    joint limits on): a state that jumps into a wall's zone gets the full wall push on
    that tick (fields are never rate-limited), on top of the rate-limited task part."""
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**PAPER, "torque_limits_nm": [1e6] * 7},
                                                 urdf_path=IIWA_URDF)
    for q, (_, link, _) in wall_cases[wall]:
        loop = ControlLoop(controller)
        loop.step(q, np.zeros(7), 0.0)
        step = loop.step(q, np.zeros(7), 0.001)  # the held pose: no spring, the task part is g(q)
        tick = step.tick
        field = step.torque_nm - arm.gravity(q) - tick.joint_limit_torque_nm
        expected, _ = expected_wall_torque(arm, q, wall)
        np.testing.assert_allclose(field, expected, rtol=1e-7, atol=1e-9)
        distance_gradient = central_gradient(lambda x, link=link: wall_distance(wall, arm.point_position(x, link)), q)
        assert field @ distance_gradient > 0.0


@pytest.mark.parametrize("wall", WALLS)
def test_wall_damping_has_the_stated_magnitude(arm, wall_cases, wall):
    """Moving in a wall's zone (joint limits off): the field damping is
    −2 ζ √(k m) (n·v) J_vᵀ n with k = |dF/dd| of the push, m = 1/(nᵀ J_v M⁻¹ J_vᵀ n) and
    v = J_v q̇ (control/field_damping.py), with J_v and M from pinocchio."""
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**PAPER, "joint_limits.enabled": False},
                                                 urdf_path=IIWA_URDF)
    rng = np.random.default_rng(8)
    for q, (_, link, d) in wall_cases[wall][:3]:  # outside the saturation distance
        dq = rng.normal(scale=0.3, size=7)
        ee = arm.ee_pose(q)
        tick = controller.compute(q, dq, Pose(ee.translation, ee.rotation))
        row = wall_normal(wall) @ arm.point_jacobian(q, link)
        mass = pin.crba(arm.model, arm.data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        effective_mass = 1.0 / float(row @ np.linalg.solve(mass, row))
        k = push_stiffness_n_per_m(d, ACTIVATION_M, GAMMA, WALL_STIFFNESS_N_PER_M)
        expected = -2.0 * 0.7 * np.sqrt(k * effective_mass) * float(row @ dq) * row
        np.testing.assert_allclose(tick.field_damping_torque_nm, expected, rtol=1e-7, atol=1e-9)


# -- joint limits ----------------------------------------------------------------------------

def eq_23(distance_rad, activation_rad, gain, saturation_rad):
    d = max(distance_rad, saturation_rad)
    return gain / d ** 2 * (1.0 / d - 1.0 / activation_rad)


@pytest.mark.parametrize("through", ["tick", "loop"])
def test_command_near_each_joint_limit_pushes_back(arm, through):
    """Each joint in turn 0.1 rad, 0.03 rad and 0.005 rad (saturated) inside each limit,
    the others mid-range, at rest at the goal, walls off: the command minus g(q) is eq.
    (23) on that joint alone (positive near the lower limit, negative near the upper)."""
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={**PAPER,
        "walls.C1.enabled": False, "walls.C2.enabled": False, "walls.C3.enabled": False,
        "torque_limits_nm": [1e6] * 7}, urdf_path=IIWA_URDF)
    lower, upper = controller.robot.limits.lower_rad, controller.robot.limits.upper_rad
    gain, activation, saturation = 0.025, 0.2, 0.02
    middle = 0.5 * (lower + upper) + 0.1
    for joint in range(7):
        for side in (-1.0, 1.0):
            for inside in (0.1, 0.03, 0.005):
                q = middle.copy()
                q[joint] = lower[joint] + inside if side < 0 else upper[joint] - inside
                ee = arm.ee_pose(q)
                if through == "tick":
                    command = controller.compute(q, np.zeros(7), Pose(ee.translation, ee.rotation)).torque_nm
                else:
                    loop = ControlLoop(controller)
                    loop.step(q, np.zeros(7), 0.0)
                    command = loop.step(q, np.zeros(7), 0.001).torque_nm
                field = command - arm.gravity(q)
                expected = np.zeros(7)
                expected[joint] = -side * eq_23(inside, activation, gain, saturation)
                np.testing.assert_allclose(field, expected, rtol=1e-9, atol=1e-9,
                                           err_msg=f"joint {joint + 1}, {inside} rad from the "
                                                   f"{'lower' if side < 0 else 'upper'} limit")
                assert -side * field[joint] > 0.0
