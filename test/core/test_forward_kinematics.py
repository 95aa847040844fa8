"""Compiled frame placements against pinocchio's own oMf (the oracle)."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.model.forward_kinematics import FramePlacements
from energy_aware_controller.model.robot_state import RobotState
from energy_aware_controller.description import iiwa7_urdf_path
from helpers import mixed_chain

pytestmark = pytest.mark.core


def pinocchio_frames(model, q, frame_ids):
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[f].homogeneous for f in frame_ids])


def assert_every_frame_matches_pinocchio(model, configurations):
    """The compiled placements of every frame of ``model`` equal pinocchio's at each q."""
    frame_ids = list(range(model.nframes))
    placements = FramePlacements(model, frame_ids)
    assert placements.compiled
    out = np.empty((len(frame_ids), 4, 4))
    for q in configurations:
        placements.compute(q, out)
        np.testing.assert_allclose(out, pinocchio_frames(model, q, frame_ids), atol=1e-12)


def test_every_iiwa_frame_matches_pinocchio():
    model = pin.buildModelFromUrdf(str(iiwa7_urdf_path()))
    rng = np.random.default_rng(3)
    assert_every_frame_matches_pinocchio(
        model, [rng.uniform(model.lowerPositionLimit, model.upperPositionLimit) for _ in range(100)])


def test_prismatic_and_unaligned_joints_match_pinocchio():
    model = mixed_chain()
    rng = np.random.default_rng(5)
    assert_every_frame_matches_pinocchio(model, [rng.uniform(-2.0, 2.0, model.nq) for _ in range(50)])


def test_other_joints_are_not_compiled():
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "continuous")  # cos/sin: nq = 2
    model.addJointFrame(j)
    model.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    model.addBodyFrame("body", j, pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0])), -1)
    assert not FramePlacements(model, [model.getFrameId("body")]).compiled


def test_robot_state_reads_pinocchio_frames():
    """The pinocchio path of the controller reads the same frames."""
    model = pin.buildModelFromUrdf(str(iiwa7_urdf_path()))
    frame_ids = list(range(model.nframes))
    q = np.array([0.1, 0.5, -0.2, -1.4, 0.3, 0.9, 0.2])
    frames = RobotState(model, model.createData(), q, np.zeros(7), frame_ids).frames
    np.testing.assert_allclose(frames, pinocchio_frames(model, q, frame_ids), atol=1e-12)
