"""The complete law (eq. 2): composition, switches, saturation, singularities, bad config."""
import numpy as np
import pytest

from energy_aware_controller.control import ConfigError, EnergyAwareController, InputError
from energy_aware_controller.config.controller_config import parameter_specs, read_parameter_file
from energy_aware_controller.control.controller import ENERGY_LABELS
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_CONFIG, IIWA_URDF, panda_urdf

pytestmark = pytest.mark.core

Q_BENT = np.array([0.2, 0.6, -0.1, -1.5, 0.2, 0.9, 0.1])  # links 6, 7 and the flange behind C1
Q_CLEAR = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])  # every point ≥ 0.16 m from every wall


@pytest.fixture(scope="module")
def controller():
    return EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)


def test_table_one_defaults_loaded(controller):
    cfg = controller.config
    np.testing.assert_allclose(cfg.stiffness.translational_n_per_m, 2000 * np.eye(3))
    np.testing.assert_allclose(cfg.stiffness.rotational_nm_per_rad, 100 * np.eye(3))
    assert cfg.energy_limit_j == 2.0 and cfg.power_limit_w == 0.5
    np.testing.assert_allclose(controller.damping_nms_per_rad, 5 * np.eye(7))
    assert [w.name for w in cfg.walls] == ["C1", "C2", "C3"]
    c2 = cfg.walls[1]
    np.testing.assert_allclose(c2.axes[2], [0, 0, -1])  # normal towards the allowed side (below)
    assert c2.signed_distance_m(np.array([0.0, 0.0, 0.85])) == pytest.approx(0.05)
    assert controller.joint_limit_field.gain_omega == 0.025


def test_sum_of_terms_is_the_command(controller):
    ee = controller.ee_pose(Q_BENT)
    goal = Pose(ee.position_m + [0.05, 0.1, -0.05], ee.rotation)
    dq = np.array([0.1, -0.2, 0.05, 0.1, 0.3, -0.1, 0.2])
    t = controller.compute(Q_BENT, dq, goal)
    total = (t.motion_torque_nm - t.damping_torque_nm - t.wall_torque_nm + t.joint_limit_torque_nm
             + t.field_damping_torque_nm + t.coriolis_torque_nm + t.gravity_torque_nm)
    assert t.field_damping_torque_nm.any()  # Q_BENT has links behind C1, and moves
    np.testing.assert_allclose(t.torque_unsaturated_nm, total, rtol=1e-12)
    np.testing.assert_allclose(t.torque_nm, np.clip(total, -controller.torque_limits_nm,
                                                     controller.torque_limits_nm))
    assert len(t.energy) == len(ENERGY_LABELS) == 10


def test_at_rest_at_the_goal_only_gravity_remains(controller):
    t = controller.compute(Q_CLEAR, np.zeros(7), controller.ee_pose(Q_CLEAR))
    assert t.min_wall_distance_m > 0.15 and not t.wall_contacts
    np.testing.assert_allclose(t.torque_nm, t.gravity_torque_nm, atol=1e-9)
    assert t.u_spring_j == pytest.approx(0.0, abs=1e-12) and t.lam == 1.0 and t.beta == 1.0


def test_gravity_and_coriolis_switches():
    off = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"compensate_gravity": False,
                                                                  "compensate_coriolis": False}, urdf_path=IIWA_URDF)
    dq = np.full(7, 0.5)
    t = off.compute(Q_BENT, dq, off.ee_pose(Q_BENT))
    assert not t.gravity_torque_nm.any() and not t.coriolis_torque_nm.any()
    on = EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF).compute(Q_BENT, dq, off.ee_pose(Q_BENT))
    np.testing.assert_allclose(on.torque_unsaturated_nm - t.torque_unsaturated_nm,
                               on.gravity_torque_nm + on.coriolis_torque_nm, atol=1e-9)


def test_saturation_to_data_sheet_limits(controller):
    limits = np.array([176, 176, 110, 110, 110, 40, 40.0])
    np.testing.assert_allclose(controller.torque_limits_nm, limits)
    ee = controller.ee_pose(Q_BENT)
    stiff = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"energy_limit_j": 1e3,
                                                                    "stiffness.translational_n_per_m": [1e5]},
                                                                    urdf_path=IIWA_URDF)
    t = stiff.compute(Q_BENT, np.zeros(7), Pose(ee.position_m + [0.3, 0.3, 0.3], ee.rotation))
    assert t.saturated_joints.any()
    assert np.all(np.abs(t.torque_nm) <= limits)


@pytest.mark.parametrize("q", [np.zeros(7), np.array([0, 0, 0, 0, 0, 0, 1.0]),
                               np.array([0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0])])
def test_finite_at_singular_configurations(controller, q):
    ee = controller.ee_pose(q)
    for goal in (ee, Pose(ee.position_m + [0.1, -0.2, -0.3], np.eye(3))):
        for dq in (np.zeros(7), np.full(7, 0.2)):
            t = controller.compute(q, dq, goal)
            assert np.all(np.isfinite(t.torque_nm)) and np.all(np.isfinite(t.energy[:8]))


def test_panda_with_locked_fingers_runs():
    urdf = str(panda_urdf())
    c = EnergyAwareController.from_parameters({
        "robot_description_file": urdf, "base_frame": "panda_link0", "ee_frame": "panda_hand_tcp",
        "joint_names": [f"panda_joint{i}" for i in range(1, 8)],
        "locked_joints.names": ["panda_finger_joint1", "panda_finger_joint2"],
        "locked_joints.positions": [0.02, 0.02],
        "points.names": ["hand"], "points.hand.link": "panda_hand",
        "walls.names": ["floor"], "walls.floor.corners_m": [-1, -1, 0.1, 1, -1, 0.1, 1, 1, 0.1, -1, 1, 0.1],
        "walls.floor.allowed_direction": [0, 0, 1], "walls.floor.points": ["hand"]})
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    ee = c.ee_pose(q)
    t = c.compute(q, np.zeros(7), Pose(ee.position_m + [0.1, 0, 0], ee.rotation))
    assert t.torque_nm.shape == (7,) and np.all(np.isfinite(t.torque_nm))
    assert np.abs(t.motion_torque_nm).max() > 0
    np.testing.assert_allclose(c.torque_limits_nm, [87, 87, 87, 87, 12, 12, 12])


@pytest.mark.parametrize("overrides, message", [
    ({"stiffness.translational_n_per_m": [2000, -1, 2000]}, "positive definite"),
    ({"stiffness.rotational_nm_per_rad": [1, 2]}, "1, 3 or 9 values"),
    ({"energy_limit_j": 0.0}, "energy_limit_j = 0.0 is below"),
    ({"energy_limit_j": float("nan")}, "energy_limit_j must be finite"),
    ({"damping_nms_per_rad": [5.0, 5.0]}, "1, 7 or 49 values"),
    ({"damping_nms_per_rad": [-5.0]}, "positive definite"),
    ({"points.link_4.link": "link_42"}, "unknown link/frame 'link_42'"),
    ({"ee_frame": "tool0"}, "'tool0'"),
    ({"joint_names": ["A1", "A2"]}, "joint_names"),
    ({"walls.C1.corners_m": [0.5, 1, 0]}, "12 values"),
    ({"walls.C2.corners_m": [0.5, 1, 0.9, 0.5, 1, 0.9, -1, -1, 0.9, -1, 1, 0.9]}, "C2"),
    ({"walls.C3.activation_distance_m": 0.0}, "activation_distance_m = 0.0 is below"),
    ({"walls.C1.points": ["elbow"]}, "unknown point"),
    ({"joint_limits.activation_distance_rad": [0.2, 0.2]}, "1 or 7 values"),
    ({"torque_limits_nm": [1, 2, 3]}, "torque_limits_nm"),
    ({"stiffnes.translational_n_per_m": [1.0]}, "unknown parameter"),
    ({"compensate_gravity": "yes"}, "true/false"),
    ({"robot_description_file": "/nonexistent/robot.urdf"}, "/nonexistent/robot.urdf"),
])
def test_bad_configuration_rejected_naming_the_value(overrides, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        EnergyAwareController.from_yaml(IIWA_CONFIG, overrides=overrides,
                                        urdf_path=overrides.get("robot_description_file", IIWA_URDF))


@pytest.mark.parametrize("q, dq, message", [
    (np.zeros(6), np.zeros(7), "7 values"),
    (np.full(7, np.nan), np.zeros(7), "finite"),
    (np.zeros(7), np.array([0, 0, np.inf, 0, 0, 0, 0]), "velocities"),
])
def test_bad_runtime_input_rejected(controller, q, dq, message):
    with pytest.raises(InputError, match=message):
        controller.compute(q, dq, controller.ee_pose(np.zeros(7)))


def test_any_array_layout_gives_the_same_tick(controller):
    """Read-only, strided, integer, list and Fortran-ordered inputs reach the compiled
    kernel as the one type it was compiled for (it never recompiles mid-motion)."""
    q = np.array([0.1, 0.5, -0.2, -1.1, 0.3, 0.8, 0.1])
    dq = np.array([0.2, -0.1, 0.3, 0.1, -0.2, 0.4, 0.05])
    goal = Pose(controller.ee_pose(q).position_m + 0.05, controller.ee_pose(q).rotation)
    reference = controller.compute(q, dq, goal)
    frozen = q.copy()
    frozen.setflags(write=False)
    strided = np.repeat(dq, 2)[::2]
    fortran_goal = Pose.trusted(np.asfortranarray(goal.position_m), np.asfortranarray(goal.rotation.T).T)
    frozen_goal = Pose.trusted(goal.position_m.copy(), goal.rotation.copy())
    frozen_goal.rotation.setflags(write=False)
    for args in ((frozen, strided, goal), (q.tolist(), dq, fortran_goal), (q, dq, frozen_goal)):
        tick = controller.compute(*args)
        np.testing.assert_array_equal(tick.torque_nm, reference.torque_nm)
    assert controller.compute(np.zeros(7, dtype=int), np.zeros(7), goal).torque_nm.dtype == float


@pytest.mark.parametrize("position, quaternion, message", [
    ([0, 0, np.nan], [0, 0, 0, 1], "position"),
    ([0, 0, 1], [0, 0, 0, 0], "zero norm"),
    ([0, 0, 1], [0, 0, np.inf, 1], "finite"),
])
def test_bad_goal_rejected(position, quaternion, message):
    with pytest.raises(InputError, match=message):
        Pose.from_position_quaternion(position, quaternion)


def test_goal_quaternion_normalised():
    pose = Pose.from_position_quaternion([0, 0, 1], [0, 0, 2.0, 2.0])
    np.testing.assert_allclose(pose.quaternion_xyzw, [0, 0, np.sqrt(0.5), np.sqrt(0.5)])


def test_every_parameter_in_the_yaml_is_in_the_schema():
    values = read_parameter_file(IIWA_CONFIG)
    names = {spec.name for spec in parameter_specs(values)}
    assert set(values) <= names
    for spec in parameter_specs(values):
        assert spec.description


def test_compiled_dynamics_tick_equals_the_pinocchio_tick(controller):
    """The one-call tick (chain dynamics, checked against pinocchio in
    test_chain_dynamics.py) gives every output of the tick that reads pinocchio, walls,
    joint-limit fields and the rate-limited shaping included."""
    oracle = EnergyAwareController(controller.config, dynamics="pinocchio", urdf_path=IIWA_URDF)
    assert controller.dynamics_compiled and not oracle.dynamics_compiled
    rng = np.random.default_rng(21)
    lower, upper = controller.robot.limits.lower_rad, controller.robot.limits.upper_rad
    active_walls = 0
    for i in range(60):
        q = Q_BENT + rng.normal(scale=0.15, size=7) if i % 2 else rng.uniform(lower, upper)
        q = np.clip(q, lower, upper)
        dq = rng.normal(scale=0.8, size=7)
        ee = controller.ee_pose(q)
        goal = Pose(ee.position_m + rng.normal(scale=0.1, size=3), ee.rotation)
        last_task = rng.normal(scale=5.0, size=7)
        ticks = [c.compute_checked(q, dq, goal, 0.7, 0.001, last_task, 0.5) for c in (controller, oracle)]
        for name in ("torque_nm", "command_nm", "task_nm", "motion_torque_nm", "damping_torque_nm", "wall_torque_nm",
                     "joint_limit_torque_nm", "field_damping_torque_nm", "coriolis_torque_nm", "gravity_torque_nm",
                     "energy", "point_distances_m"):
            np.testing.assert_allclose(getattr(ticks[0], name), getattr(ticks[1], name), rtol=1e-9, atol=1e-9,
                                       err_msg=name)
        for name in ("rate_limited_joints", "command_saturated_joints", "saturated_joints"):
            np.testing.assert_array_equal(getattr(ticks[0], name), getattr(ticks[1], name), err_msg=name)
        np.testing.assert_allclose(ticks[0].ee_pose.position_m, ticks[1].ee_pose.position_m, atol=1e-12)
        active_walls += len(ticks[0].wall_contacts)
        assert len(ticks[0].wall_contacts) == len(ticks[1].wall_contacts)
    assert active_walls > 0  # the wall fields were exercised


def test_unknown_dynamics_source_rejected(controller):
    with pytest.raises(ConfigError, match="dynamics must be one of"):
        EnergyAwareController(controller.config, dynamics="mujoco", urdf_path=IIWA_URDF)


def test_a_payload_reaches_the_compiled_dynamics():
    """The payload is added to the model's inertias; the chain tables read them, so the
    compiled tick's gravity holds the payload like pinocchio's does (and differs from
    the bare arm's by the payload's weight)."""
    loaded = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"payload.mass_kg": 2.0,
                                                                     "payload.com_in_ee_m": [0.0, 0.05, 0.1]},
                                                                     urdf_path=IIWA_URDF)
    bare = EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)
    oracle = EnergyAwareController(loaded.config, robot=loaded.robot, dynamics="pinocchio")
    q = np.array([0.3, 0.7, -0.2, -1.2, 0.4, 0.8, 0.1])
    goal = loaded.ee_pose(q)
    ticks = [c.compute(q, np.zeros(7), goal) for c in (loaded, oracle, bare)]
    np.testing.assert_allclose(ticks[0].gravity_torque_nm, ticks[1].gravity_torque_nm, rtol=1e-10, atol=1e-10)
    assert abs(ticks[0].gravity_torque_nm[1] - ticks[2].gravity_torque_nm[1]) > 1.0  # 2 kg on a ~0.6 m lever
