"""A base frame that is not the world (``base_frame`` on a moving link): the tick's
end-effector pose is the flange in that frame (pinocchio's oMf[base]⁻¹ oMf[ee]) and a
goal given in it pulls as the same goal given in the world to a controller whose base is
the world."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control import EnergyAwareController
from energy_aware_controller.model.pose import Pose
from helpers import IIWA_URDF

pytestmark = pytest.mark.core

COMMON = {"walls.names": [], "points.names": [], "joint_limits.enabled": False}
Q = np.array([0.7, -0.4, 0.3, -1.5, 0.6, 0.9, -0.2])
DQ = np.array([0.1, -0.2, 0.05, 0.1, -0.1, 0.2, 0.3])


@pytest.mark.parametrize("base_frame", ["link_1", "link_3"])  # origin on the world's z axis, off it
def test_the_tick_pose_and_pull_are_in_the_base_frame(base_frame):
    on_base = EnergyAwareController.from_parameters({**COMMON, "base_frame": base_frame}, urdf_path=IIWA_URDF)
    on_world = EnergyAwareController.from_parameters({**COMMON, "base_frame": "link_0"}, urdf_path=IIWA_URDF)
    model = on_base.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, Q)
    base = data.oMf[on_base.robot.frame_id(base_frame)]
    assert not base.isIdentity()
    assert (np.abs(base.translation[:2]).min() > 0.05) == (base_frame == "link_3")
    flange_in_base = base.actInv(data.oMf[on_base.robot.frame_id("link_ee")])
    goal_in_base = pin.SE3(flange_in_base.rotation @ pin.exp3(np.array([0.05, -0.03, 0.02])),
                           flange_in_base.translation + np.array([0.01, -0.02, 0.015]))
    goal_in_world = base * goal_in_base
    tick = on_base.compute(Q, DQ, Pose(goal_in_base.translation, goal_in_base.rotation))
    np.testing.assert_allclose(tick.ee_pose.position_m, flange_in_base.translation, atol=1e-12)
    np.testing.assert_allclose(tick.ee_pose.rotation, flange_in_base.rotation, atol=1e-12)
    same = on_world.compute(Q, DQ, Pose(goal_in_world.translation, goal_in_world.rotation))
    assert tick.u_spring_j == pytest.approx(same.u_spring_j, rel=1e-9) and tick.u_spring_j > 0.05
    np.testing.assert_allclose(tick.motion_torque_nm, same.motion_torque_nm, rtol=1e-9, atol=1e-12)
