"""WallField.evaluate's records against closed forms (several walls and points, points no
wall acts on, per-point rotations), the push stiffness |dF/dd| for γ other than 2, and
signed_distance_m with a radius."""
import numpy as np
import pytest
import pinocchio as pin

from energy_aware_controller.control.virtual_walls import WallField
from energy_aware_controller.control.wall_definitions import VirtualWall
from energy_aware_controller.control.wall_potential import push_stiffness_n_per_m, repulsive_potential
from helpers import IIWA_URDF

pytestmark = pytest.mark.core

C1_CORNERS = np.array([[0.5, 1, 0], [0.5, 1, 0.9], [0.5, -1, 0], [0.5, -1, 0.9]], float)  # x = 0.5, keep x < 0.5
FLOOR_CORNERS = np.array([[-1, -1, 0.1], [1, -1, 0.1], [1, 1, 0.1], [-1, 1, 0.1]], float)  # z = 0.1, keep z > 0.1


@pytest.mark.parametrize("gamma", [1.0, 1.5, 3.0])
def test_push_stiffness_is_the_derivative_of_the_push_for_any_gamma(gamma):
    """|dF/dd| of F(d) = l σ(d) d, σ of eq. (19), by central differences."""
    stiffness, activation = 40.0, 0.05

    def force(d):
        return stiffness * repulsive_potential(d, activation, gamma) * d

    for d in (0.004, 0.011, 0.027, 0.049):
        derivative = (force(d + 1e-8) - force(d - 1e-8)) / 2e-8
        assert push_stiffness_n_per_m(d, activation, gamma, stiffness) == pytest.approx(abs(derivative), rel=1e-5)
    assert push_stiffness_n_per_m(0.0501, activation, gamma, stiffness) == 0.0


def test_at_the_activation_distance_the_field_is_on():
    """Eq. (19)'s σ holds for d ≤ x: at d = x exactly σ = 0, and for γ = 1 the push
    F = l (1 − d/x) has the slope l/x there (the side d ≤ x), not 0."""
    assert repulsive_potential(0.05, 0.05, 1.0) == 0.0
    assert push_stiffness_n_per_m(0.05, 0.05, 1.0, 40.0) == pytest.approx(40.0 / 0.05)
    assert push_stiffness_n_per_m(0.05, 0.05, 2.0, 40.0) == 0.0


def test_signed_distance_subtracts_the_radius():
    wall = VirtualWall("C1", C1_CORNERS, np.array([-1.0, 0.0, 0.0]), ("p",))
    assert wall.signed_distance_m([0.47, 0.2, 0.4]) == pytest.approx(0.03)
    assert wall.signed_distance_m([0.47, 0.2, 0.4], 0.01) == pytest.approx(0.02)
    assert wall.signed_distance_m([0.52, 0.2, 0.4], 0.01) == pytest.approx(-0.03)
    assert wall.signed_distance_m(np.array([0.47, 0.0, -0.04]), 0.01) == pytest.approx(0.05 - 0.01)  # edge


def _walls():
    c1 = VirtualWall("C1", C1_CORNERS, np.array([-1.0, 0.0, 0.0]), ("a", "c"), activation_distance_m=0.05,
                     gamma=2.0, repulsive_stiffness_n_per_m=10.0 * np.eye(3), damping_ratio=0.3)
    floor = VirtualWall("floor", FLOOR_CORNERS, np.array([0.0, 0.0, 1.0]), ("a",), activation_distance_m=0.08,
                        gamma=3.0, repulsive_stiffness_n_per_m=25.0 * np.eye(3), saturation_distance_m=0.01,
                        damping_ratio=0.7)
    off = VirtualWall("off", C1_CORNERS, np.array([1.0, 0.0, 0.0]), ("b",), enabled=False)
    return c1, floor, off


ROTATIONS = {0: pin.exp3(np.array([0.3, -0.5, 0.2])),
             2: pin.exp3(np.array([-1.1, 0.4, 0.9]))}


def test_wall_field_records_every_active_pair():
    """Points a (both walls act on it), b (only a disabled wall: not used), c (C1 only),
    each with its own rotation; radii 0.01, 0, 0.005."""
    c1, floor, off = _walls()
    field = WallField([c1, floor, off], ["a", "b", "c"], [0.01, 0.0, 0.005])
    np.testing.assert_array_equal(field.used_points, [0, 2])
    a = np.array([0.47, 0.1, 0.15])  # 0.03 − 0.01 = 0.02 m from C1, 0.05 − 0.01 = 0.04 m above the floor
    c = np.array([0.497, -0.3, 0.6])  # 0.003 − 0.005 = −0.002 m: behind C1's surface, saturated
    distances, pushes = field.evaluate(np.array([a, c]), lambda i: ROTATIONS[i])
    assert distances.shape == (2,)
    np.testing.assert_allclose(distances, [0.02, -0.002], atol=1e-12)  # each point's nearest wall
    expected = {  # (wall, point): (point index, d, field distance, x, γ, l, ζ, normal)
        ("C1", "a"): (0, 0.02, 0.02, 0.05, 2.0, 10.0, 0.3, [-1.0, 0.0, 0.0]),
        ("floor", "a"): (0, 0.04, 0.04, 0.08, 3.0, 25.0, 0.7, [0.0, 0.0, 1.0]),
        ("C1", "c"): (2, -0.002, 0.005, 0.05, 2.0, 10.0, 0.3, [-1.0, 0.0, 0.0]),
    }
    assert sorted((p.wall, p.point) for p in pushes) == sorted(expected)
    for push in pushes:
        index, d, field_d, x, gamma, lam, zeta, normal = expected[(push.wall, push.point)]
        sigma = repulsive_potential(field_d, x, gamma)
        assert push.point_index == index
        assert push.signed_distance_m == pytest.approx(d, abs=1e-12)
        assert push.sigma == pytest.approx(sigma, rel=1e-12)
        assert push.stiffness_n_per_m == pytest.approx(push_stiffness_n_per_m(field_d, x, gamma, lam), rel=1e-12)
        assert push.damping_ratio == zeta
        assert push.normal_world.shape == (3,)
        np.testing.assert_allclose(push.normal_world, normal, atol=1e-12)
        assert push.wrench_in_point.shape == (6,)
        # eq. (2) subtracts the attracting spring: the net force is σ l d along the normal (isotropic L),
        # given in the point's own frame
        force_world = -ROTATIONS[index] @ push.wrench_in_point[:3]
        np.testing.assert_allclose(force_world, sigma * lam * field_d * np.array(normal), rtol=1e-9, atol=1e-9)


def test_points_out_of_reach_give_no_pushes_and_their_distances():
    c1, floor, _ = _walls()
    field = WallField([c1, floor], ["a", "c"], [0.0, 0.0])
    far = np.array([[0.2, 0.0, 0.5], [0.3, 0.0, 0.5]])  # 0.3 m and 0.2 m from C1, a 0.4 m above the floor
    distances, pushes = field.evaluate(far, lambda i: np.eye(3))
    assert pushes == []
    np.testing.assert_allclose(distances, [0.3, 0.2], atol=1e-12)


def test_a_field_without_used_points_evaluates_to_nothing():
    _, _, off = _walls()
    field = WallField([off], ["a", "b"], [0.0, 0.0])
    assert field.used_points.shape == (0,)
    distances, pushes = field.evaluate(np.zeros((0, 3)), lambda i: np.eye(3))
    assert distances.shape == (0,) and pushes == []


def _tilted_wall(seed):
    """A rectangle with its centre off every axis and its sides along no world axis."""
    rng = np.random.default_rng(seed)
    rotation = pin.exp3(rng.normal(0.0, 1.0, 3))
    center = rng.uniform(-1.0, 1.0, 3)
    half = rng.uniform(0.1, 0.6, 2)
    e1, e2, n = rotation.T
    corners = np.array([center + su * half[0] * e1 + sv * half[1] * e2 for su in (1, -1) for sv in (1, -1)])
    w = VirtualWall("tilted", corners[rng.permutation(4)], n, ("p",), activation_distance_m=0.3)
    return w, center, half, e1, e2, n, rng


def _nearest_on_rectangle(point, center, half, e1, e2):
    s, t = (point - center) @ e1, (point - center) @ e2
    clamped = (float(np.clip(s, -half[0], half[0])), float(np.clip(t, -half[1], half[1])))
    return center + clamped[0] * e1 + clamped[1] * e2, clamped == (s, t)


@pytest.mark.parametrize("seed", range(4))
def test_distance_and_push_direction_of_a_tilted_wall(seed):
    """Against the nearest point of the rectangle (its in-plane coordinates clamped to the
    sides): over the rectangle the signed normal coordinate and the normal; beyond a side
    the distance to that point and the direction from it."""
    w, center, half, e1, e2, n, rng = _tilted_wall(seed)
    field = WallField([w], ["p"], [0.0])
    inside = beyond = 0
    for _ in range(60):
        point = center + rng.uniform(-1.5, 1.5) * half[0] * e1 + rng.uniform(-1.5, 1.5) * half[1] * e2 \
            + rng.uniform(-0.2, 0.25) * n
        nearest, over = _nearest_on_rectangle(point, center, half, e1, e2)
        if over:
            expected, direction = float((point - center) @ n), n
        else:
            expected = float(np.linalg.norm(point - nearest))
            direction = (point - nearest) / expected
        inside += over
        beyond += not over
        assert w.signed_distance_m(point) == pytest.approx(expected, abs=1e-12)
        distances, pushes = field.evaluate(point[None, :], lambda i: np.eye(3))
        assert distances[0] == pytest.approx(expected, abs=1e-12)
        if expected > 0.3:  # beyond the activation distance
            assert pushes == []
        elif expected > 0.005:  # not saturated: the push is along the direction from the rectangle
            assert len(pushes) == 1
            np.testing.assert_allclose(pushes[0].normal_world, direction, atol=1e-9)
            # isotropic L = 10 I: the stiffness along any push direction is nᵀ L n = 10
            assert pushes[0].stiffness_n_per_m == pytest.approx(push_stiffness_n_per_m(expected, 0.3, 2.0, 10.0),
                                                                rel=1e-9)
    assert inside >= 10 and beyond >= 10


def test_a_point_only_a_later_wall_acts_on_gets_its_push():
    """The pairs are skipped per wall: a point C1 does not act on still meets the floor."""
    c1 = VirtualWall("C1", C1_CORNERS, np.array([-1.0, 0.0, 0.0]), ("a",))
    only_floor = VirtualWall("floor", FLOOR_CORNERS, np.array([0.0, 0.0, 1.0]), ("d",), activation_distance_m=0.08)
    field = WallField([c1, only_floor], ["a", "d"], [0.0, 0.0])
    np.testing.assert_array_equal(field.acts, [[1.0, 0.0], [0.0, 1.0]])
    distances, pushes = field.evaluate(np.array([[0.47, 0.0, 0.5], [0.0, 0.0, 0.14]]), lambda i: np.eye(3))
    assert sorted((p.wall, p.point) for p in pushes) == [("C1", "a"), ("floor", "d")]
    np.testing.assert_allclose(distances, [0.03, 0.04], atol=1e-12)


def test_a_point_exactly_at_the_activation_distance_is_in_the_field():
    """Eq. (19) holds for d ≤ x: at d = x the pair is active with σ = 0 (and, for γ = 1, the
    push's slope l/x, which the field damping uses)."""
    w = VirtualWall("C1", C1_CORNERS, np.array([-1.0, 0.0, 0.0]), ("p",), activation_distance_m=0.25, gamma=1.0,
                    repulsive_stiffness_n_per_m=40.0 * np.eye(3))
    _, pushes = WallField([w], ["p"], [0.0]).evaluate(np.array([[0.25, 0.0, 0.5]]), lambda i: np.eye(3))
    assert len(pushes) == 1 and pushes[0].signed_distance_m == 0.25 and pushes[0].sigma == 0.0
    assert pushes[0].stiffness_n_per_m == pytest.approx(40.0 / 0.25)
    _, beyond = WallField([w], ["p"], [0.0]).evaluate(np.array([[0.2499, 0.0, 0.5]]), lambda i: np.eye(3))
    assert beyond == []


def test_the_ticks_wall_contacts_carry_the_world_force_of_a_rotated_link():
    """Through the controller: a point on a link in a general orientation near C1 (L = 10 I):
    the contact's world force is σ l max(d, d_sat) along C1's normal (−x)."""
    from energy_aware_controller.control.controller import EnergyAwareController

    controller = EnergyAwareController.from_parameters({
        "points.names": ["tip"], "points.tip.link": "link_ee", "points.tip.offset_m": [0.02, -0.03, 0.05],
        "walls.names": ["C1"], "walls.C1.corners_m": C1_CORNERS.ravel().tolist(),
        "walls.C1.allowed_direction": [-1.0, 0, 0], "walls.C1.points": ["tip"]}, urdf_path=IIWA_URDF)
    q = np.array([0.3, -0.2, -0.4, -1.6, 0.6, 0.5, 0.8])  # the tip ≈ 26 mm in front of C1, within its sides
    tick = controller.compute(q, np.zeros(7), controller.ee_pose(q))
    assert len(tick.wall_contacts) == 1
    contact = tick.wall_contacts[0]
    field_distance = max(contact.signed_distance_m, 0.005)
    assert 0.005 < contact.signed_distance_m < 0.05
    np.testing.assert_allclose(contact.force_world_n, [-contact.sigma * 10.0 * field_distance, 0.0, 0.0],
                               rtol=1e-9, atol=1e-9)
