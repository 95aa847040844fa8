"""Virtual walls (eqs. 16–22): geometry validation, field magnitudes, direction, sums."""
import numpy as np
import pinocchio as pin
import pytest

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.errors import ConfigError
from energy_aware_controller.control.virtual_walls import WallField
from energy_aware_controller.control.wall_definitions import VirtualWall
from energy_aware_controller.control.wall_potential import repulsive_potential
from helpers import IIWA_CONFIG, IIWA_URDF

pytestmark = pytest.mark.core

C1_CORNERS = np.array([[0.5, 1, 0], [0.5, 1, 0.9], [0.5, -1, 0], [0.5, -1, 0.9]], float)


def wall(**kw):
    args = dict(name="C1", corners_m=C1_CORNERS, allowed_direction=np.array([-1.0, 0, 0]), point_names=("p",))
    args.update(kw)
    return VirtualWall(**args)


def push_force(w, point, radius=0.0):
    """Net force on a point (eq. 2 subtracts the attracting spring), world frame."""
    field = WallField([w], ["p"], [radius])
    _, pushes = field.evaluate(np.array([point]), lambda i: np.eye(3))
    return sum((-p.wrench_in_point[:3] for p in pushes), np.zeros(3)), pushes


def test_sigma_definition():
    assert repulsive_potential(0.025, 0.05, 2.0) == pytest.approx(0.5 * (40 - 20) ** 2)
    assert repulsive_potential(0.051, 0.05, 2.0) == 0.0


@pytest.mark.parametrize("distance, force", [(0.025, 50.0), (0.010, 320.0)])
def test_table_one_force_magnitudes(distance, force):
    net, pushes = push_force(wall(), [0.5 - distance, 0.2, 0.4])
    np.testing.assert_allclose(net, [-force, 0, 0], rtol=1e-12, atol=1e-9)
    assert pushes[0].signed_distance_m == pytest.approx(distance)


def test_anisotropic_l_follows_eq_17():
    """Eq. (17)'s force is −½ (Rᵀ L p + L Rᵀ p): half of L read in the wall frame (whose z is
    the normal, world −x here: L_zz = 30), half in the link frame (world axes: L_xx = 10)."""
    stiffness = np.diag([10.0, 20.0, 30.0])
    net, _ = push_force(wall(repulsive_stiffness_n_per_m=stiffness), [0.48, 0.0, 0.5])
    sigma = repulsive_potential(0.02, 0.05, 2.0)
    np.testing.assert_allclose(net, [-sigma * 0.02 * 0.5 * (30.0 + 10.0), 0.0, 0.0], atol=1e-9)


def test_zero_beyond_activation_distance():
    net, pushes = push_force(wall(), [0.5 - 0.0501, 0.0, 0.5])
    assert not pushes and not net.any()


@pytest.mark.parametrize("depth", [0.0, 0.003, 0.02, 0.2])
def test_pushes_back_at_and_behind_the_wall_never_flips(depth):
    saturated, _ = push_force(wall(), [0.5 - 0.005, 0.0, 0.5])
    net, pushes = push_force(wall(), [0.5 + depth, 0.0, 0.5])
    np.testing.assert_allclose(net, saturated, rtol=1e-12)
    assert net[0] < 0.0  # towards x < 0.5, the allowed side
    assert pushes[0].signed_distance_m == pytest.approx(-depth)


def test_radius_keeps_the_sphere_surface_out():
    net, pushes = push_force(wall(), [0.5 - 0.035, 0.0, 0.5], radius=0.01)
    assert pushes[0].signed_distance_m == pytest.approx(0.025)
    assert net[0] == pytest.approx(-50.0)


def test_beyond_the_edge_the_field_acts_from_the_edge():
    # below the wall's bottom edge (z < 0) and just in front of it: distance to the edge
    net, pushes = push_force(wall(), [0.49, 0.0, -0.02])
    assert pushes[0].signed_distance_m == pytest.approx(np.hypot(0.01, 0.02))
    direction = np.array([-0.01, 0.0, -0.02]) / np.hypot(0.01, 0.02)
    np.testing.assert_allclose(net / np.linalg.norm(net), direction, atol=1e-12)


def test_corner_order_does_not_matter():
    a = wall()
    b = wall(corners_m=C1_CORNERS[[3, 0, 2, 1]])
    point = np.array([0.47, 0.3, 0.2])
    assert a.signed_distance_m(point) == pytest.approx(b.signed_distance_m(point))


@pytest.mark.parametrize("corners, message", [
    (np.array([[0.5, 1, 0.9], [0.5, 1, 0.9], [-1, -1, 0.9], [-1, 1, 0.9]]), "parallelogram"),  # Table I's typo
    (np.zeros((4, 3)), "degenerate"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0], [1, 1, 0.3]]), "planar"),
    (np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [1.5, 1, 0]]), "rectangle"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1e-9, 0], [1, 1e-9, 0]]), "degenerate"),
    (np.full((4, 3), np.nan), "finite"),
    (np.zeros((3, 3)), "4 finite"),
])
def test_bad_wall_geometry_rejected(corners, message):
    with pytest.raises(ConfigError, match=message) as info:
        wall(corners_m=corners)
    assert "C1" in str(info.value)


@pytest.mark.parametrize("kwargs, message", [
    (dict(allowed_direction=np.array([0.0, 1.0, 0.0])), "plane"),
    (dict(activation_distance_m=0.0), "activation distance"),
    (dict(gamma=-1.0), "gamma"),
    (dict(saturation_distance_m=0.06), "saturation"),
    (dict(repulsive_stiffness_n_per_m=-np.eye(3)), "positive definite"),
    (dict(point_names=()), "no points"),
])
def test_bad_wall_field_settings_rejected(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        wall(**kwargs)


def test_several_links_and_walls_sum_to_individual_jacobian_transposes():
    """τ_CC = Σ_i Σ_j J_iᵀ w_ij (22): the controller's sum equals per-pair world-force Jacobians."""
    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)
    model = controller.robot.model
    data = model.createData()
    # a pose with links 6 and 7 close to C1 and C2 at once
    q = np.array([0.0, 0.2, 0.0, -1.0, 0.0, -0.5, 0.0])
    goal = controller.ee_pose(q)
    tick = controller.compute(q, np.zeros(7), goal)
    assert len(tick.wall_contacts) >= 2
    assert len({c.wall for c in tick.wall_contacts}) >= 2
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    expected = np.zeros(7)
    for contact in tick.wall_contacts:
        point = next(p for p in controller.points if p.name == contact.point)
        frame = model.getFrameId(point.link)
        jacobian_world = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        # isotropic L on a link origin: a pure force, σ l d along the normal
        expected -= jacobian_world[:3].T @ contact.force_world_n
    np.testing.assert_allclose(-tick.wall_torque_nm, -expected, rtol=1e-9, atol=1e-9)
    for contact in tick.wall_contacts:
        field_distance = max(contact.signed_distance_m, 0.005)
        assert np.linalg.norm(contact.force_world_n) == pytest.approx(contact.sigma * 10.0 * field_distance)


def test_point_jacobian_transpose_matches_finite_differences():
    """The kernels' J_v(p) = J_v − p̂ J_ω on an offset point: nᵀ J_v(p) and J(p)ᵀ (f, m)
    against finite differences of the point's position and pinocchio's angular Jacobian."""
    from energy_aware_controller.model.robot_state import (RobotState, add_wrench_torque,
                                                           directional_jacobian_row, support_mask)

    controller = EnergyAwareController.from_yaml(IIWA_CONFIG, urdf_path=IIWA_URDF)
    model = controller.robot.model
    data = model.createData()
    frame = model.getFrameId("link_4")
    offset = np.array([0.03, -0.05, 0.1])
    q = np.array([0.3, 0.5, -0.2, -1.2, 0.4, 0.7, 0.1])
    state = RobotState(model, data, q, np.zeros(7), [frame])
    placement = state.frames[0]
    point = placement[:3, :3] @ offset + placement[:3, 3]
    support = support_mask(model, frame)
    np.testing.assert_array_equal(support, [1, 1, 1, 1, 0, 0, 0])

    def position(qq):
        d = model.createData()
        pin.framesForwardKinematics(model, d, qq)
        return d.oMf[frame].rotation @ offset + d.oMf[frame].translation

    fd = np.array([(position(q + 1e-7 * e) - position(q - 1e-7 * e)) / 2e-7 for e in np.eye(7)]).T
    direction = np.array([0.6, -0.0, 0.8])
    row = np.empty(7)
    directional_jacobian_row(state.jacobian_world, support, point, direction, row)
    np.testing.assert_allclose(row, direction @ fd, atol=1e-7)
    force, moment = np.array([3.0, -1.0, 2.0]), np.array([0.2, 0.5, -0.4])
    torque = np.zeros(7)
    add_wrench_torque(state.jacobian_world, support, point, force, moment, torque)
    angular = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[3:]
    np.testing.assert_allclose(torque, fd.T @ force + angular.T @ moment, atol=1e-6)


def test_controller_wall_field_with_offset_point_pushes_away():
    controller = EnergyAwareController.from_parameters({
        "points.names": ["tip"], "points.tip.link": "link_ee", "points.tip.offset_m": [0.0, 0.0, 0.05],
        "points.tip.radius_m": 0.01, "walls.names": ["C1"],
        "walls.C1.corners_m": C1_CORNERS.ravel().tolist(), "walls.C1.allowed_direction": [-1.0, 0, 0],
        "walls.C1.points": ["tip"]}, urdf_path=IIWA_URDF)
    q = np.array([0.0, 0.75, 0.0, -0.75, 0.0, 0.5, 0.0])
    tick = controller.compute(q, np.zeros(7), controller.ee_pose(q))
    assert tick.wall_contacts and tick.wall_contacts[0].point == "tip"
    assert tick.wall_contacts[0].force_world_n[0] < 0.0
