"""τ_CC = Σ_i Σ_j J_iᵀ w_ij (eq. 22) with the pairs' full wrenches: an anisotropic L
(eqs. 17–18 with Q = ½ tr(L) I − L) gives a pair a moment, m = −½ σ r × (Q r), besides its
force; the tick's wall torque is the sum of J_v(p)ᵀ f + J_ωᵀ m over the pairs, each wrench
from the pair table rotated into the world by the point's frame, J from pinocchio
(``LOCAL_WORLD_ALIGNED`` at the link, shifted to the point)."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.wall_pairs import PAIR_WRENCH
from test_loop_stability import controller_for
from test_wall_cap_joint_limit import posture, tick_at

pytestmark = pytest.mark.core

ANISOTROPIC_L = [20.0, 0.0, 6.0, 0.0, 8.0, 3.0, 6.0, 3.0, 14.0]  # N/m, symmetric positive definite


@pytest.mark.parametrize("a7", [0.0, 0.8, -1.3])
def test_the_wall_torque_sums_each_pairs_force_and_moment(a7):
    controller = controller_for(1, **{"walls.C3.repulsive_stiffness_n_per_m": ANISOTROPIC_L,
                                      "points.flange.offset_m": [0.02, -0.01, 0.03]})
    q = posture(controller, 0.35, 0.115, [0.0, 0.6, 0.3, -1.6, 0.4, 1.0, a7])
    tick = tick_at(controller, q)
    assert tick.wall_contacts
    model = controller.robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    walls, names = tick.contact_names
    table = tick.contact_table
    expected = np.zeros(7)
    largest_moment = 0.0
    for u, w in zip(*np.nonzero(table[:, :, 0])):
        point = next(p for p in controller.points if p.name == names[u])
        frame = model.getFrameId(point.link)
        rotation = data.oMf[frame].rotation
        lever = rotation @ point.offset_in_link_m
        jacobian = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        jacobian_point = jacobian[:3] - pin.skew(lever) @ jacobian[3:]
        wrench = table[u, w, PAIR_WRENCH:PAIR_WRENCH + 6]
        expected += jacobian_point.T @ (rotation @ wrench[:3]) + jacobian[3:].T @ (rotation @ wrench[3:])
        largest_moment = max(largest_moment, float(np.linalg.norm(wrench[3:]) / np.linalg.norm(wrench[:3])))
    assert largest_moment > 1e-3  # m/|f| in m: the moment is there
    np.testing.assert_allclose(tick.wall_torque_nm, expected, rtol=1e-9, atol=1e-12)
