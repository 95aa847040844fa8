"""Damping inside the constraint fields (control/field_damping.py): passive, scaled as stated,
off at ζ = 0, and it stops a link ringing against a wall or limit in the simulator."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.control.joint_limit_field import JointLimitField
from energy_aware_controller.control.wall_potential import push_stiffness_n_per_m, repulsive_potential
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

Q_BENT = np.array([0.2, 0.6, -0.1, -1.5, 0.2, 0.9, 0.1])  # links 6, 7 and the flange in C1's field


def test_push_stiffness_is_the_derivative_of_the_push():
    for d in (0.008, 0.02, 0.04):
        force = lambda x: 10.0 * repulsive_potential(x, 0.05, 2.0) * x  # noqa: E731
        fd = (force(d + 1e-7) - force(d - 1e-7)) / 2e-7
        assert push_stiffness_n_per_m(d, 0.05, 2.0, 10.0) == pytest.approx(abs(fd), rel=1e-5)
    assert push_stiffness_n_per_m(0.06, 0.05, 2.0, 10.0) == 0.0


def test_joint_limit_stiffness_is_the_derivative_of_the_torque():
    field = JointLimitField(np.array([-2.0]), np.array([2.0]), 0.2, 0.025)
    for q in (-1.95, -1.9, 1.85):
        fd = (field.torque_nm(np.array([q + 1e-7]))[0] - field.torque_nm(np.array([q - 1e-7]))[0]) / 2e-7
        assert field.stiffness_nm_per_rad(np.array([q]))[0] == pytest.approx(abs(fd), rel=1e-5)
    assert field.stiffness_nm_per_rad(np.array([0.0]))[0] == 0.0


def controllers():
    # the stability caps off: they share one budget between the damping terms, and here the
    # field damping alone is to differ
    damped = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"stability_caps": False}, urdf_path=IIWA_URDF)
    paper = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={
        "stability_caps": False, "wall_approach.deceleration_m_per_s2": 0.0,
        "joint_limits.damping_ratio": 0.0, **{f"walls.{w}.damping_ratio": 0.0 for w in ("C1", "C2", "C3")}},
        urdf_path=IIWA_URDF)
    return damped, paper


def test_field_damping_only_dissipates_and_is_off_at_zero_ratio():
    damped, paper = controllers()
    rng = np.random.default_rng(4)
    active = 0
    for _ in range(100):
        q = Q_BENT + rng.normal(size=7) * 0.05
        q[3] = -2.094 + rng.uniform(0.03, 0.15)  # A4 in its limit zone too
        dq = rng.normal(size=7) * 0.3
        goal = damped.ee_pose(q)
        tick = damped.compute(q, dq, goal)
        assert float(tick.field_damping_torque_nm @ dq) <= 1e-12
        active += bool(tick.field_damping_torque_nm.any())
        plain = paper.compute(q, dq, goal)
        assert not plain.field_damping_torque_nm.any()
        np.testing.assert_allclose(tick.torque_unsaturated_nm - tick.field_damping_torque_nm,
                                   plain.torque_unsaturated_nm, atol=1e-9)
    assert active == 100


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_joint_limit_damping_has_the_stated_magnitude(side):
    """Near the lower (side −1) and the upper (side +1) limit of A4, moving towards it;
    the largest joint-limit torque is reported too."""
    damped, _ = controllers()
    q = np.array([0.0, -0.3, 0.0, 2.0 * side, 0.0, 1.0, 0.0])  # only A4 in its zone (0.094 rad from a limit)
    dq = np.zeros(7)
    dq[3] = 0.2 * side
    tick = damped.compute(q, dq, damped.ee_pose(q))
    model = damped.robot.model
    mass = pin.crba(model, model.createData(), q)
    k = damped.joint_limit_field.stiffness_nm_per_rad(q)[3]
    expected = -2 * 0.7 * np.sqrt(k * mass[3, 3]) * dq[3]
    assert not tick.wall_contacts
    assert tick.field_damping_torque_nm[3] == pytest.approx(expected, rel=1e-9)
    assert -side * tick.field_damping_torque_nm[3] > 0.0  # resists the motion towards the limit
    assert tick.max_jla_torque_nm == pytest.approx(abs(damped.joint_limit_field.torque_nm(q)[3]), rel=1e-12)
    assert tick.max_jla_torque_nm > 0.0
    np.testing.assert_array_equal(np.delete(tick.field_damping_torque_nm, 3), 0.0)


def test_wall_damping_resists_the_normal_velocity_only():
    damped, _ = controllers()
    q = Q_BENT
    tick = damped.compute(q, np.zeros(7), damped.ee_pose(q))
    assert not tick.field_damping_torque_nm.any()  # at rest: nothing to damp
    model = damped.robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jacobian = pin.getFrameJacobian(model, data, model.getFrameId("link_ee"), pin.LOCAL_WORLD_ALIGNED)[:3]
    # a joint velocity that moves the flange along the wall (y), not towards it (x)
    dq_along = np.linalg.pinv(jacobian) @ np.array([0.0, 0.05, 0.0])
    dq_towards = np.linalg.pinv(jacobian) @ np.array([0.05, 0.0, 0.0])
    along = damped.compute(q, dq_along, damped.ee_pose(q))
    towards = damped.compute(q, dq_towards, damped.ee_pose(q))
    assert np.linalg.norm(towards.field_damping_torque_nm) > 10 * np.linalg.norm(along.field_damping_torque_nm)


def test_soft_velocity_limit_damps_only_the_excess():
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, overrides={"velocity_limits.fraction": 0.8},
                                                 urdf_path=IIWA_URDF)
    q = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])  # clear of every field
    soft = 0.8 * controller.robot.limits.velocity_rad_per_s
    dq = np.zeros(7)
    dq[2] = soft[2] * 0.99
    assert not controller.compute(q, dq, controller.ee_pose(q)).field_damping_torque_nm.any()
    dq[2] = soft[2] + 0.5
    tick = controller.compute(q, dq, controller.ee_pose(q))
    expected = np.zeros(7)
    expected[2] = -30.0 * 0.5
    np.testing.assert_allclose(tick.field_damping_torque_nm, expected, atol=1e-12)
    dq[2] = -soft[2] - 0.25  # the other direction
    tick = controller.compute(q, dq, controller.ee_pose(q))
    expected[2] = 30.0 * 0.25
    np.testing.assert_allclose(tick.field_damping_torque_nm, expected, atol=1e-12)
    dq[2] = soft[2] + 0.5
    # with a 1 ms loop the gain is capped at M_ii / dt for digital stability
    model = controller.robot.model
    m33 = pin.crba(model, model.createData(), q)[2, 2]
    capped = controller.compute_checked(q, dq, controller.ee_pose(q), 1.0, control_period_s=0.001)
    assert capped.field_damping_torque_nm[2] == pytest.approx(-min(30.0, m33 / 0.001) * 0.5)
    off = EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)  # off by default
    assert not off.compute(q, dq, off.ee_pose(q)).field_damping_torque_nm.any()
