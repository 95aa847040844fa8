"""Compiled chain dynamics against pinocchio's own M, C q̇ + g, g and J (the oracle)."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.model.chain_dynamics import ChainDynamics
from energy_aware_controller.description import iiwa7_urdf_path
from helpers import mixed_chain

pytestmark = pytest.mark.core


def assert_dynamics_match_pinocchio(model, states):
    dynamics = ChainDynamics(model)
    assert dynamics.compiled
    n = model.nv
    joints = np.empty((model.njoints, 4, 4))
    mass, jacobian = np.full((n, n), np.nan), np.full((6, n), np.nan)
    nonlinear, gravity = np.full(n, np.nan), np.full(n, np.nan)
    data = model.createData()
    for q, dq in states:
        dynamics.compute(q, dq, joints, mass, jacobian, nonlinear, gravity)
        pin.computeAllTerms(model, data, q, dq)
        expected_gravity = pin.computeGeneralizedGravity(model, data, q)
        scale = max(1.0, float(np.abs(data.M).max()))
        np.testing.assert_allclose(mass, data.M, atol=1e-10 * scale)
        np.testing.assert_allclose(jacobian, data.J, atol=1e-12)
        np.testing.assert_allclose(nonlinear, data.nle, atol=1e-9 * max(1.0, float(np.abs(data.nle).max())))
        np.testing.assert_allclose(gravity, expected_gravity,
                                   atol=1e-10 * max(1.0, float(np.abs(expected_gravity).max())))
        np.testing.assert_allclose(joints, np.array([m.homogeneous for m in data.oMi]), atol=1e-12)


def test_iiwa_dynamics_match_pinocchio():
    model = pin.buildModelFromUrdf(str(iiwa7_urdf_path()))
    rng = np.random.default_rng(7)
    states = [(rng.uniform(model.lowerPositionLimit, model.upperPositionLimit), rng.uniform(-2.0, 2.0, model.nv))
              for _ in range(100)]
    states.append((np.zeros(model.nq), np.zeros(model.nv)))
    assert_dynamics_match_pinocchio(model, states)


def test_mixed_chain_with_armature_and_other_gravity_matches_pinocchio():
    """Unaligned and prismatic joints, rotor armature, a tilted gravity vector."""
    model = mixed_chain()
    model.armature = np.array([0.1, 0.0, 0.3, 0.05, 0.2])
    model.gravity = pin.Motion(np.array([1.0, -2.0, -9.0]), np.zeros(3))
    rng = np.random.default_rng(9)
    assert_dynamics_match_pinocchio(model, [(rng.uniform(-2.0, 2.0, model.nq), rng.uniform(-3.0, 3.0, model.nv))
                                            for _ in range(50)])


def test_a_branching_tree_matches_pinocchio():
    """Two branches off one joint: the mass matrix couples no joints of different branches."""
    model = pin.Model()
    rng = np.random.default_rng(13)
    trunk = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "trunk")
    model.appendBodyToJoint(trunk, pin.Inertia.Random(), pin.SE3.Identity())
    for branch in ("a", "b"):
        parent = trunk
        for i in range(2):
            placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3)
            parent = model.addJoint(parent, pin.JointModelRY() if i else pin.JointModelPX(), placement, f"{branch}{i}")
            model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    assert_dynamics_match_pinocchio(model, [(rng.uniform(-2.0, 2.0, model.nq), rng.uniform(-3.0, 3.0, model.nv))
                                            for _ in range(30)])


def test_continuous_joints_are_not_compiled():
    model = pin.Model()
    model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "continuous")
    assert not ChainDynamics(model).compiled
