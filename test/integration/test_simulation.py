"""The ROS-free Simulation: gravity, external loads and their moment arm, clamping,
brake, setting the state, the unchecked step, input validation. Oracles: pinocchio on
the same URDF (gravity, Jacobians)."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.errors import ConfigError, InputError
from energy_aware_controller.model.robot_model import RobotModel
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.sim.mujoco_plant import PlantOptions
from energy_aware_controller.model.iiwa7 import IIWA7_START_POSE_RAD
from energy_aware_controller.sim.simulation import Simulation

pytestmark = pytest.mark.integration

Q0 = np.array(IIWA7_START_POSE_RAD)


@pytest.fixture(scope="module")
def robot():
    return RobotModel.from_urdf(iiwa7_urdf_path())


@pytest.fixture
def sim():
    simulation = Simulation.from_urdf(iiwa7_urdf_path())
    simulation.reset(Q0)
    return simulation


def world_jacobian_at_origin(robot, q, frame):
    """6 x n [linear; angular] Jacobian of ``frame``'s origin, world axes (pinocchio)."""
    data = robot.model.createData()
    frame_id = robot.frame_id(frame)
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    return pin.getFrameJacobian(robot.model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)


def test_zero_torque_falls_and_gravity_compensation_holds(sim, robot):
    for _ in range(300):
        sim.step(np.zeros(7))
    assert np.abs(sim.q_rad - Q0).max() > 0.05, "without torque the arm must fall"

    sim.reset(Q0)
    for _ in range(1000):
        sim.step(robot.gravity_torque_nm(sim.q_rad))
    assert np.abs(sim.q_rad - Q0).max() < 1e-6
    assert np.abs(sim.qd_rad_per_s).max() < 1e-6
    assert sim.time_s == pytest.approx(1.0)
    np.testing.assert_allclose(sim.applied_torque_nm, robot.gravity_torque_nm(sim.q_rad), atol=1e-9)


def test_body_positions_match_pinocchio(sim, robot):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, Q0)
    for link in ("link_4", "link_7", "link_ee"):
        np.testing.assert_allclose(sim.body_position_m(link),
                                   data.oMf[robot.frame_id(link)].translation, atol=1e-9)


@pytest.mark.parametrize("link", ["link_4", "link_7"])
def test_wrench_acts_at_the_body_origin(sim, robot, link):
    """The joint torque of a wrench at the origin is J_origin^T (f, m) — not J_com^T.

    Read with the brake engaged: the brakes then hold exactly gravity minus the load.
    """
    force, torque = np.array([30.0, -20.0, 10.0]), np.array([1.0, 2.0, -3.0])
    sim.engage_brake()
    sim.step()
    held_unloaded = sim.applied_torque_nm
    sim.set_external_wrench(link, force, torque)
    sim.step()
    load_nm = held_unloaded - sim.applied_torque_nm
    expected = world_jacobian_at_origin(robot, Q0, link).T @ np.r_[force, torque]
    np.testing.assert_allclose(load_nm, expected, atol=1e-9)
    np.testing.assert_allclose(held_unloaded, robot.gravity_torque_nm(Q0), atol=1e-9)


def test_force_moves_the_pushed_body_along_the_force(sim, robot):
    start = sim.body_position_m("link_ee")
    sim.set_external_wrench("link_ee", [0.0, 20.0, 0.0])
    for _ in range(100):
        sim.step(robot.gravity_torque_nm(sim.q_rad))
    moved = sim.body_position_m("link_ee") - start
    assert moved[1] > 5e-3 and abs(moved[1]) > 3 * abs(moved[0])
    # a zero wrench clears it: the arm then only coasts
    sim.set_external_wrench("link_ee", [0.0, 0.0, 0.0])
    assert not sim.data.xfrc_applied.any()


def test_external_joint_torques_act_until_replaced(sim, robot):
    sim.set_external_joint_torques([0, 0, 0, 0, 0, 0, 2.0])
    for _ in range(100):
        sim.step(robot.gravity_torque_nm(sim.q_rad))
    assert sim.q_rad[6] > Q0[6] + 0.01
    velocity = sim.qd_rad_per_s[6]
    sim.set_external_joint_torques(np.zeros(7))
    sim.step(robot.gravity_torque_nm(sim.q_rad))
    assert sim.qd_rad_per_s[6] <= velocity


def test_commands_beyond_the_limits_are_clamped_and_reported(sim):
    command = np.array([500.0, 0, 0, 0, 0, 0, -41.0])
    report = sim.step(command)
    assert report.clamped.tolist() == [True, False, False, False, False, False, True]
    assert report.any_clamped
    assert sim.applied_torque_nm[0] == pytest.approx(176.0)
    assert sim.applied_torque_nm[6] == pytest.approx(-40.0)
    assert not sim.step(np.zeros(7)).any_clamped


def test_brake_holds_position_and_release_lets_it_move(sim, robot):
    sim.engage_brake()
    for _ in range(500):
        report = sim.step(np.full(7, 5.0))
        assert report.braked
    np.testing.assert_array_equal(sim.q_rad, Q0)
    assert not sim.qd_rad_per_s.any()
    assert sim.time_s == pytest.approx(0.5)
    np.testing.assert_allclose(sim.applied_torque_nm, robot.gravity_torque_nm(Q0), atol=1e-9)
    sim.release_brake()
    for _ in range(200):
        sim.step(np.zeros(7))
    assert np.abs(sim.q_rad - Q0).max() > 0.01


def test_step_finite_steps_like_step(sim):
    checked = Simulation.from_urdf(iiwa7_urdf_path())
    checked.reset(Q0)
    for k in range(50):
        command = np.array([300.0, -20.0, 5.0, 1.0, -2.0, 0.5, -45.0]) * np.sin(0.1 * k)
        report, report_checked = sim.step_finite(command), checked.step(command.tolist())
        np.testing.assert_array_equal(report.clamped, report_checked.clamped)
        assert report.time_s == report_checked.time_s
    np.testing.assert_array_equal(sim.q_rad, checked.q_rad)
    np.testing.assert_array_equal(sim.qd_rad_per_s, checked.qd_rad_per_s)
    np.testing.assert_array_equal(sim.applied_torque_nm, checked.applied_torque_nm)


def test_set_state_sets_q_and_qd_without_integrating(sim, robot):
    sim.step(np.zeros(7))
    time_s = sim.time_s
    q = Q0 + 0.1
    qd = np.linspace(-0.5, 0.5, 7)
    sim.set_state(q.tolist(), qd.tolist())
    np.testing.assert_array_equal(sim.q_rad, q)
    np.testing.assert_array_equal(sim.qd_rad_per_s, qd)
    assert sim.time_s == time_s
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    frame = robot.model.getFrameId("link_7")
    np.testing.assert_allclose(sim.body_position_m("link_7"), data.oMf[frame].translation, atol=1e-9)
    sim.set_state_finite(Q0, np.zeros(7))
    np.testing.assert_array_equal(sim.q_rad, Q0)
    assert not sim.qd_rad_per_s.any()


def test_set_state_while_braked_moves_the_hold(sim):
    sim.engage_brake()
    sim.set_state(Q0 + 0.2, np.zeros(7))
    sim.step(np.full(7, 5.0))
    np.testing.assert_array_equal(sim.q_rad, Q0 + 0.2)


def test_set_state_respects_the_joint_names_order():
    reversed_names = [f"A{i}" for i in range(7, 0, -1)]
    simulation = Simulation.from_urdf(iiwa7_urdf_path(), joint_names=reversed_names)
    simulation.set_state(Q0[::-1], np.arange(7.0)[::-1])
    np.testing.assert_array_equal(simulation.data.qpos, Q0)
    np.testing.assert_array_equal(simulation.data.qvel, np.arange(7.0))
    np.testing.assert_array_equal(simulation.q_rad, Q0[::-1])


def test_joint_names_order_is_respected():
    reversed_names = [f"A{i}" for i in range(7, 0, -1)]
    simulation = Simulation.from_urdf(iiwa7_urdf_path(), joint_names=reversed_names)
    simulation.reset(Q0[::-1])
    np.testing.assert_array_equal(simulation.data.qpos, Q0)
    assert simulation.torque_upper_nm.tolist() == [40, 40, 110, 110, 110, 176, 176]


def test_payload_adds_gravity_load(robot):
    heavy = Simulation.from_urdf(iiwa7_urdf_path(), PlantOptions(payload_mass_kg=2.0))
    heavy.reset(Q0)
    heavy.engage_brake()
    heavy.step()
    assert abs(heavy.applied_torque_nm[1] - robot.gravity_torque_nm(Q0)[1]) > 1.0


@pytest.mark.parametrize("call, named", [
    (lambda s: s.step([1.0, 2.0]), "got 2"),
    (lambda s: s.step([0, 0, float("nan"), 0, 0, 0, 0]), "nan"),
    (lambda s: s.step([0, 0, 0, float("inf"), 0, 0, 0]), "inf"),
    (lambda s: s.set_external_wrench("link_99", [1, 0, 0]), "'link_99'"),
    (lambda s: s.set_external_wrench("link_3", [1, 0]), "got 2"),
    (lambda s: s.set_external_wrench("link_3", [1, 0, 0], [0, float("nan"), 0]), "nan"),
    (lambda s: s.set_external_joint_torques(np.zeros(6)), "got 6"),
    (lambda s: s.reset([0.0] * 8), "got 8"),
    (lambda s: s.step("abc"), "'abc'"),
    (lambda s: s.set_state([0.0] * 6, [0.0] * 7), "got 6"),
    (lambda s: s.set_state([0.0] * 7, [0, 0, 0, 0, 0, float("nan"), 0]), "nan"),
])
def test_bad_inputs_raise_naming_the_value(sim, call, named):
    with pytest.raises(InputError, match=None) as info:
        call(sim)
    assert named in str(info.value)


def test_bad_joint_names_are_config_errors():
    with pytest.raises(ConfigError, match="'B1'"):
        Simulation.from_urdf(iiwa7_urdf_path(), joint_names=["B1", "A2"])
    with pytest.raises(ConfigError, match="missing"):
        Simulation.from_urdf(iiwa7_urdf_path(), joint_names=["A1", "A2"])
