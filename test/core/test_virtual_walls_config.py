"""A wall's and a constrained point's validation, each error's full text, the tolerances
and boundaries of each check, and what a valid wall derives (its frame, centre, extents,
co-stiffness, the kernels' table) and a WallField's point/wall bookkeeping."""
import re

import numpy as np
import pytest

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.control.virtual_walls import WallField
from energy_aware_controller.control.wall_definitions import ConstrainedPoint, wall_table
from test_virtual_walls import C1_CORNERS, wall

pytestmark = pytest.mark.core


def refused(message, **kw):
    with pytest.raises(ConfigError) as info:
        wall(**kw)
    assert str(info.value) == message
    return info.value


# -- what a valid wall derives ----------------------------------------------------------------------
def test_a_wall_derives_its_right_handed_frame_centre_and_extents():
    w = wall(corners_m=C1_CORNERS.ravel().tolist(), point_names=["p", "q"])  # 12 numbers, a list of names
    assert w.corners_m.shape == (4, 3) and w.corners_m.dtype == float
    np.testing.assert_array_equal(w.corners_m, C1_CORNERS)
    assert w.point_names == ("p", "q")
    np.testing.assert_array_equal(w.allowed_direction, [-1.0, 0.0, 0.0])
    # corner 0's neighbours: u along the 0.9 m side (z), v along the 2 m side; n to the allowed side (−x)
    np.testing.assert_allclose(w.axes, [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(np.cross(w.axes[0], w.axes[1]), w.axes[2], atol=1e-15)  # right-handed
    np.testing.assert_allclose(w.center_m, [0.5, 0.0, 0.45], atol=1e-15)
    np.testing.assert_allclose(w.half_extents_m, [0.45, 1.0], atol=1e-15)
    integral = wall(corners_m=[[0, 0, 0], [1, 0, 0], [0, 2, 0], [1, 2, 0]], allowed_direction=[0, 0, 1])
    assert integral.corners_m.dtype == float and integral.allowed_direction.dtype == float  # stored as floats


@pytest.mark.parametrize("allowed", [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-0.2, 3.0, 5.0], [0.7, -1.0, 0.4]])
def test_the_frame_is_right_handed_with_n_to_the_allowed_side(allowed):
    w = wall(allowed_direction=np.array(allowed))
    np.testing.assert_allclose(w.axes @ w.axes.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(w.axes) == pytest.approx(1.0)
    assert w.axes[2] @ np.array(allowed) > 0.0
    assert w.signed_distance_m(w.center_m + 0.01 * np.sign(allowed[0]) * np.array([1.0, 0, 0])) \
        == pytest.approx(0.01)


def test_the_stiffness_is_validated_and_its_co_stiffness_stored():
    stiffness = np.array([[10.0, 1.0, 0.0], [1.0, 20.0, 2.0], [0.0, 2.0, 30.0]])
    w = wall(repulsive_stiffness_n_per_m=stiffness.ravel().tolist())  # nine values
    np.testing.assert_array_equal(w.repulsive_stiffness_n_per_m, stiffness)
    np.testing.assert_allclose(w.co_stiffness_q, 0.5 * np.trace(stiffness) * np.eye(3) - stiffness)
    with pytest.raises(ConfigError, match=r"^wall 'C1' repulsive stiffness L .*positive definite"):
        wall(repulsive_stiffness_n_per_m=np.diag([-10.0, 10.0, 10.0]))


def test_the_kernels_table_holds_each_walls_parameters():
    a = wall(activation_distance_m=0.07, gamma=3.0, saturation_distance_m=0.004, damping_ratio=0.4,
             repulsive_stiffness_n_per_m=np.diag([10.0, 20.0, 30.0]))
    b = wall(name="C2", allowed_direction=np.array([1.0, 0, 0]))
    table = wall_table([a, b])
    assert table.shape == (2, 12, 3)
    for row, w in zip(table, (a, b)):
        np.testing.assert_array_equal(row[0:3], w.axes)
        np.testing.assert_array_equal(row[3], w.center_m)
        np.testing.assert_array_equal(row[4], [*w.half_extents_m, w.activation_distance_m])
        np.testing.assert_array_equal(row[5], [w.gamma, w.saturation_distance_m, w.damping_ratio])
        np.testing.assert_array_equal(row[6:9], w.repulsive_stiffness_n_per_m)
        np.testing.assert_array_equal(row[9:12], w.co_stiffness_q)
    assert wall_table([]).shape == (0, 12, 3)


def test_a_wall_field_keeps_the_enabled_walls_and_which_points_they_act_on():
    a = wall(name="A", point_names=("p2", "p0"))
    b = wall(name="B", allowed_direction=np.array([1.0, 0, 0]), point_names=("p2",))
    off = wall(name="off", point_names=("p1",), enabled=False)
    field = WallField([a, off, b], ["p0", "p1", "p2", "p3"], [0.01, 0.02, 0.03, 0.04])
    assert [w.name for w in field.walls] == ["A", "B"]
    assert field.point_names == ("p0", "p1", "p2", "p3")
    np.testing.assert_array_equal(field.used_points, [0, 2])
    assert field.used_points.dtype == np.int64
    np.testing.assert_array_equal(field.acts, [[1.0, 0.0], [1.0, 1.0]])  # rows p0, p2; columns A, B
    assert field.acts.dtype == np.float64
    np.testing.assert_array_equal(field.radii_m, [0.01, 0.03])
    np.testing.assert_array_equal(field.table, wall_table([a, b]))
    empty = WallField([off], ["p0", "p1"], [0.0, 0.0])
    assert empty.acts.shape == (0, 0) and empty.used_points.shape == (0,) and empty.radii_m.shape == (0,)


# -- errors, with their full text -------------------------------------------------------------------
def test_bad_corner_arrays_are_named():
    refused("wall 'C1': corners must be 4 finite 3-D points (12 numbers), got [[0, 0, 0], [1, 0, 0], [0, 1, 0]]",
            corners_m=[[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    bad = C1_CORNERS.copy()
    bad[2, 1] = np.inf
    refused(f"wall 'C1': corners must be 4 finite 3-D points (12 numbers), got {bad.tolist()}", corners_m=bad)
    refused("wall 'C1': corners must be 4 finite 3-D points (12 numbers), got [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, "
            "8.0, 9.0, 10.0, 11.0, 12.0, 13.0]", corners_m=np.arange(1.0, 14.0))


def test_degenerate_walls_are_named():
    refused("wall 'C1' is degenerate: all corners coincide at [1.0, 2.0, 3.0]",
            corners_m=np.tile([1.0, 2.0, 3.0], (4, 1)))
    thin = np.array([[0, 0, 0], [1, 0, 0], [0, 1e-7, 0], [1, 1e-7, 0]], float)
    refused("wall 'C1' is degenerate: a side is 1e-07 m long", corners_m=thin, allowed_direction=np.array([0, 0, 1.0]))


def test_the_smallest_walls_accepted():
    """A side of exactly 1 µm and corners exactly 1 µm from the centre are still walls."""
    one_micron_side = np.array([[0, 0, 0], [1, 0, 0], [0, 1e-6, 0], [1, 1e-6, 0]], float)
    w = wall(corners_m=one_micron_side, allowed_direction=np.array([0, 0, 1.0]))
    assert w.half_extents_m.min() == pytest.approx(0.5e-6)
    tiny = np.array([[1e-6, 1e-6, 0], [1e-6, -1e-6, 0], [-1e-6, 1e-6, 0], [-1e-6, -1e-6, 0]])
    assert wall(corners_m=tiny, allowed_direction=np.array([0, 0, 1.0])).half_extents_m == pytest.approx([1e-6, 1e-6])


def _saddle(half_m, out_of_plane_m):
    """A square of side 2·half in the xy plane with its corners alternately ±δ out of it:
    the corners' out-of-plane spread (third singular value about their mean) is 2δ."""
    a, d = half_m, out_of_plane_m
    return np.array([[a, a, d], [a, -a, -d], [-a, a, -d], [-a, -a, d]])


@pytest.mark.parametrize("half_m, accepted_m, refused_m", [(0.5, 0.4e-6, 0.6e-6), (5.0, 2.4e-6, 2.6e-6)])
def test_planarity_tolerance_is_a_millionth_of_the_wall_at_least_a_micron(half_m, accepted_m, refused_m):
    up = np.array([0, 0, 1.0])
    wall(corners_m=_saddle(half_m, accepted_m), allowed_direction=up)
    corners = _saddle(half_m, refused_m)
    error = refused_prefix(f"wall 'C1': corners {corners.tolist()} are not planar (out-of-plane spread ",
                           corners_m=corners, allowed_direction=up)
    spread = float(re.search(r"spread (\S+) m\)$", error).group(1))
    assert spread == pytest.approx(2 * refused_m, rel=1e-2)


def refused_prefix(prefix, **kw):
    with pytest.raises(ConfigError) as info:
        wall(**kw)
    assert str(info.value).startswith(prefix), str(info.value)
    return str(info.value)


def test_corners_that_are_not_a_parallelogram_or_not_a_rectangle():
    repeated = np.array([[0.5, 1, 0.9], [0.5, 1, 0.9], [-1, -1, 0.9], [-1, 1, 0.9]])  # Table I's typo
    refused(f"wall 'C1': corners {repeated.tolist()} do not form a parallelogram "
            "(check for repeated or mistyped corners)", corners_m=repeated, allowed_direction=np.array([0, 0, 1.0]))
    kite = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1.2, 1.2, 0]])
    refused_prefix(f"wall 'C1': corners {kite.tolist()} do not form a parallelogram",
                   corners_m=kite, allowed_direction=np.array([0, 0, 1.0]))
    skew = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [1.5, 1, 0]])
    refused(f"wall 'C1': corners {skew.tolist()} are not a rectangle (diagonals of unequal length)",
            corners_m=skew, allowed_direction=np.array([0, 0, 1.0]))


@pytest.mark.parametrize("skew_m, ok", [(5e-7, True), (2e-6, False)])
def test_rectangle_tolerance(skew_m, ok):
    """Sheared by ε: the half diagonals differ by ≈ ε/√2; a millionth of the wall is allowed."""
    corners = np.array([[0, 0, 0], [1, 0, 0], [skew_m, 1, 0], [1 + skew_m, 1, 0]])
    if ok:
        wall(corners_m=corners, allowed_direction=np.array([0, 0, 1.0]))
    else:
        refused_prefix(f"wall 'C1': corners {corners.tolist()} are not a rectangle",
                       corners_m=corners, allowed_direction=np.array([0, 0, 1.0]))


def test_allowed_direction_errors():
    refused("wall 'C1': allowed_direction must be 3 finite numbers, got [1.0, 0.0]", allowed_direction=[1.0, 0.0])
    refused("wall 'C1': allowed_direction must be 3 finite numbers, got [-1.0, nan, 0.0]",
            allowed_direction=[-1.0, float("nan"), 0.0])
    refused("wall 'C1': allowed_direction [0.0, 1.0, 0.0] lies in the wall's plane (normal [1.0, 0.0, -0.0]); "
            "it must point to the allowed side", allowed_direction=np.array([0.0, 1.0, 0.0]))


def test_allowed_direction_tolerance_scales_with_its_length():
    """|a·n| < 1e-9 · max(1, |a|) is in the plane; exactly at the bound it is not."""
    assert wall(allowed_direction=np.array([-1e-9, 1.0, 0.0])).axes[2] == pytest.approx([-1.0, 0.0, 0.0])
    refused_prefix("wall 'C1': allowed_direction", allowed_direction=np.array([-0.9e-9, 1.0, 0.0]))
    refused_prefix("wall 'C1': allowed_direction", allowed_direction=np.array([-5e-9, 10.0, 0.0]))
    assert wall(allowed_direction=np.array([2e-8, 10.0, 0.0])).axes[2] == pytest.approx([1.0, 0.0, 0.0])


@pytest.mark.parametrize("kwargs, message", [
    (dict(activation_distance_m=0.0), "wall 'C1': activation distance must be > 0 m, got 0.0"),
    (dict(activation_distance_m=float("inf")), "wall 'C1': activation distance must be > 0 m, got inf"),
    (dict(gamma=0.0), "wall 'C1': gamma must be > 0, got 0.0"),
    (dict(gamma=float("nan")), "wall 'C1': gamma must be > 0, got nan"),
    (dict(saturation_distance_m=0.0), "wall 'C1': saturation distance must be in (0, activation distance 0.05) m, "
                                      "got 0.0"),
    (dict(saturation_distance_m=0.05), "wall 'C1': saturation distance must be in (0, activation distance 0.05) m, "
                                       "got 0.05"),
    (dict(saturation_distance_m=float("nan")), "wall 'C1': saturation distance must be in (0, activation distance "
                                               "0.05) m, got nan"),
    (dict(damping_ratio=-0.01), "wall 'C1': damping_ratio must be in [0, 10], got -0.01"),
    (dict(damping_ratio=10.001), "wall 'C1': damping_ratio must be in [0, 10], got 10.001"),
    (dict(damping_ratio=float("inf")), "wall 'C1': damping_ratio must be in [0, 10], got inf"),
    (dict(point_names=()), "wall 'C1' acts on no points: list at least one constrained point"),
])
def test_bad_field_settings_are_named(kwargs, message):
    refused(message, **kwargs)


def test_field_settings_at_their_bounds_are_accepted():
    assert wall(activation_distance_m=1e-3, saturation_distance_m=1e-6).activation_distance_m == 1e-3
    assert wall(activation_distance_m=0.4, saturation_distance_m=0.399).saturation_distance_m == 0.399
    assert wall(gamma=0.5).gamma == 0.5
    assert wall(damping_ratio=0.0).damping_ratio == 0.0
    assert wall(damping_ratio=10.0).damping_ratio == 10.0
    assert wall(damping_ratio=0.5).damping_ratio == 0.5
    assert wall(point_names=(), enabled=False).point_names == ()  # a disabled wall needs no points


# -- constrained points --------------------------------------------------------------------------------
def test_constrained_point_validation():
    point = ConstrainedPoint("tip", "link_ee", [0, 0, 1], 0.0)  # integers and radius 0 accepted
    assert point.offset_in_link_m.dtype == float
    np.testing.assert_array_equal(point.offset_in_link_m, [0.0, 0.0, 1.0])
    assert ConstrainedPoint("a", "link_7").offset_in_link_m.shape == (3,)
    for offset in ([0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, np.nan, 0.0]):
        with pytest.raises(ConfigError) as info:
            ConstrainedPoint("tip", "link_ee", offset)
        assert str(info.value) == f"point 'tip': offset must be 3 finite numbers (m), got {offset!r}"
    for radius in (-0.001, float("inf"), float("nan")):
        with pytest.raises(ConfigError) as info:
            ConstrainedPoint("tip", "link_ee", [0.0, 0.0, 0.0], radius)
        assert str(info.value) == f"point 'tip': radius must be finite and >= 0 m, got {radius!r}"
    assert ConstrainedPoint("tip", "link_ee", [0.0, 0.0, 0.0], 0.5).radius_m == 0.5


def test_parallelogram_tolerance_is_a_micron_for_walls_up_to_a_metre():
    """One corner of a unit square moved 3 µm along the other diagonal: opposite corners
    then miss each other's mirror image by 1.5 µm, more than the 1 µm allowed."""
    moved = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    moved[3, :2] += 3e-6 * np.array([1.0, -1.0]) / np.sqrt(2.0)
    refused_prefix(f"wall 'C1': corners {moved.tolist()} do not form a parallelogram",
                   corners_m=moved, allowed_direction=np.array([0, 0, 1.0]))


def test_rectangle_tolerance_grows_with_a_large_wall():
    """A 10 m square sheared by 4 µm: half diagonals ≈ 2.8 µm apart, within 1e-6 × 5 m."""
    sheared = np.array([[0, 0, 0], [10, 0, 0], [4e-6, 10, 0], [10 + 4e-6, 10, 0]])
    assert wall(corners_m=sheared, allowed_direction=np.array([0, 0, 1.0])).half_extents_m \
        == pytest.approx([5.0, 5.0])


def test_a_thin_sheared_wall_is_refused_by_its_corner_angle():
    """1 m × 1 cm, the short sides sheared by 0.5 µm: the diagonals agree within the
    tolerance, but the sides meet at cos = 0.5 µm / 1 cm = 5e-5."""
    sheared = np.array([[0, 0, 0], [1, 0, 0], [5e-7, 0.01, 0], [1 + 5e-7, 0.01, 0]])
    error = refused_prefix(f"wall 'C1': corners {sheared.tolist()} are not planar rectangle corners (sides at cos = ",
                           corners_m=sheared, allowed_direction=np.array([0, 0, 1.0]))
    assert float(re.search(r"cos = (\S+)\)$", error).group(1)) == pytest.approx(5e-5, rel=1e-2)
    square = np.array([[0, 0, 0], [1, 0, 0], [5e-7, 1, 0], [1 + 5e-7, 1, 0]])  # the same shear on a square: cos 5e-7
    wall(corners_m=square, allowed_direction=np.array([0, 0, 1.0]))
