"""Cartesian virtual walls: repulsive potential fields on link points (paper eqs. 16–22).

A wall C_j is a planar rectangle given by its four corners (any order) and the side
the robot must stay on. Its frame sits at the projection of the constrained point
onto the rectangle, z axis = the wall normal pointing to the allowed side.

For a constrained point i (a link frame origin, or a point on the link body with a
radius) and wall j, d is the distance from the point to its projection onto the
rectangle (clamped to the edges) minus the point's radius, and

    σ(d) = (1/γ) (1/d − 1/x)^γ   if d ≤ x,   0 otherwise                  (19)

Eqs. (17)–(18) are the spatial spring of eqs. (5)–(6) with only a translational
co-stiffness ``Q = ½ tr(L) I − L`` scaled by σ (20), between the point's frame and
the wall frame: by itself it attracts the point to the wall, and eq. (2) subtracts
``τ_CC = Σ_i Σ_j J_iᵀ w_ij`` (21)–(22), so the net effect repels. With L = l·I the
net force is ``σ(d) l d`` along the wall normal, away from the wall.

The field never flips: when the projection falls inside the rectangle the spring
acts along the normal with the signed distance, and a point at d ≤ d_sat (on, or
behind, the wall) gets the saturated push of d = d_sat, back towards the allowed
side. Beyond the rectangle's edges the field acts along the line from the nearest
edge point (the rectangle is a thin plate there).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError
from .spatial_spring import co_stiffness, translational_spring_wrench, validated_stiffness


def repulsive_potential(distance_m: float, activation_distance_m: float, gamma: float) -> float:
    """σ(d) of eq. (19); d must be > 0 (callers saturate it)."""
    if distance_m > activation_distance_m:
        return 0.0
    return (1.0 / gamma) * (1.0 / distance_m - 1.0 / activation_distance_m) ** gamma


@dataclass(frozen=True)
class ConstrainedPoint:
    """A point on a link: ``offset_in_link_m`` in the link frame, sphere ``radius_m``."""

    name: str
    link: str
    offset_in_link_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius_m: float = 0.0

    def __post_init__(self) -> None:
        offset = np.asarray(self.offset_in_link_m, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ConfigError(f"point {self.name!r}: offset must be 3 finite numbers (m), "
                              f"got {self.offset_in_link_m!r}")
        if not (np.isfinite(self.radius_m) and self.radius_m >= 0.0):
            raise ConfigError(f"point {self.name!r}: radius must be finite and >= 0 m, got {self.radius_m!r}")
        object.__setattr__(self, "offset_in_link_m", offset)


@dataclass(frozen=True)
class VirtualWall:
    """A rectangular wall (eq. 19's C_j) with its field parameters (Table I)."""

    name: str
    corners_m: np.ndarray
    allowed_direction: np.ndarray
    point_names: tuple[str, ...]
    activation_distance_m: float = 0.05
    gamma: float = 2.0
    repulsive_stiffness_n_per_m: np.ndarray = field(default_factory=lambda: 10.0 * np.eye(3))
    saturation_distance_m: float = 0.005
    enabled: bool = True
    # derived (set in __post_init__)
    center_m: np.ndarray = field(init=False, repr=False)
    axes: np.ndarray = field(init=False, repr=False)          # rows: u, v, n (n to the allowed side)
    half_extents_m: np.ndarray = field(init=False, repr=False)
    co_stiffness_q: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        corners = np.asarray(self.corners_m, dtype=float)
        if corners.shape == (12,):
            corners = corners.reshape(4, 3)
        if corners.shape != (4, 3) or not np.all(np.isfinite(corners)):
            raise ConfigError(f"wall {self.name!r}: corners must be 4 finite 3-D points (12 numbers), "
                              f"got {np.asarray(self.corners_m).tolist()}")
        center = corners.mean(axis=0)
        rel = corners - center
        scale = float(np.abs(rel).max())
        if scale < 1e-6:
            raise ConfigError(f"wall {self.name!r} is degenerate: all corners coincide at {center.tolist()}")
        thickness = float(np.linalg.svd(rel, compute_uv=False)[2])
        if thickness > 1e-6 * max(1.0, scale):
            raise ConfigError(f"wall {self.name!r}: corners {corners.tolist()} are not planar "
                              f"(out-of-plane spread {thickness:.3g} m)")
        # a rectangle: the corners pair up as opposite ends of two equal diagonals
        partner = [int(np.argmin(np.linalg.norm(rel + rel[i], axis=1))) for i in range(4)]
        if partner[0] == 0 or any(partner[partner[i]] != i for i in range(4)) \
                or np.max(np.linalg.norm(rel + rel[partner], axis=1)) > 1e-6 * max(1.0, scale):
            raise ConfigError(f"wall {self.name!r}: corners {corners.tolist()} do not form a parallelogram "
                              "(check for repeated or mistyped corners)")
        radii = np.linalg.norm(rel, axis=1)
        if np.ptp(radii) > 1e-6 * max(1.0, scale):
            raise ConfigError(f"wall {self.name!r}: corners {corners.tolist()} are not a rectangle "
                              "(diagonals of unequal length)")
        neighbours = [i for i in range(1, 4) if i != partner[0]]
        edge_u = corners[neighbours[0]] - corners[0]
        edge_v = corners[neighbours[1]] - corners[0]
        len_u, len_v = float(np.linalg.norm(edge_u)), float(np.linalg.norm(edge_v))
        if min(len_u, len_v) < 1e-6:
            raise ConfigError(f"wall {self.name!r} is degenerate: a side is {min(len_u, len_v):.3g} m long")
        u, v = edge_u / len_u, edge_v / len_v
        if abs(float(u @ v)) > 1e-6:
            raise ConfigError(f"wall {self.name!r}: corners {corners.tolist()} are not planar rectangle "
                              f"corners (sides at cos = {float(u @ v):.3g})")
        n = np.cross(u, v)
        allowed = np.asarray(self.allowed_direction, dtype=float)
        if allowed.shape != (3,) or not np.all(np.isfinite(allowed)):
            raise ConfigError(f"wall {self.name!r}: allowed_direction must be 3 finite numbers, "
                              f"got {self.allowed_direction!r}")
        side = float(allowed @ n)
        if abs(side) < 1e-9 * max(1.0, float(np.linalg.norm(allowed))):
            raise ConfigError(f"wall {self.name!r}: allowed_direction {allowed.tolist()} lies in the wall's "
                              f"plane (normal {n.tolist()}); it must point to the allowed side")
        if side < 0.0:
            n, v = -n, -v
        if not (np.isfinite(self.activation_distance_m) and self.activation_distance_m > 0.0):
            raise ConfigError(f"wall {self.name!r}: activation distance must be > 0 m, "
                              f"got {self.activation_distance_m!r}")
        if not (np.isfinite(self.gamma) and self.gamma > 0.0):
            raise ConfigError(f"wall {self.name!r}: gamma must be > 0, got {self.gamma!r}")
        if not (np.isfinite(self.saturation_distance_m)
                and 0.0 < self.saturation_distance_m < self.activation_distance_m):
            raise ConfigError(f"wall {self.name!r}: saturation distance must be in (0, activation distance "
                              f"{self.activation_distance_m}) m, got {self.saturation_distance_m!r}")
        stiffness = validated_stiffness(self.repulsive_stiffness_n_per_m,
                                        f"wall {self.name!r} repulsive stiffness L", positive_definite=True)
        if not self.point_names and self.enabled:
            raise ConfigError(f"wall {self.name!r} acts on no points: list at least one constrained point")
        object.__setattr__(self, "corners_m", corners)
        object.__setattr__(self, "allowed_direction", allowed)
        object.__setattr__(self, "point_names", tuple(self.point_names))
        object.__setattr__(self, "repulsive_stiffness_n_per_m", stiffness)
        object.__setattr__(self, "center_m", corners[0] + 0.5 * (edge_u + edge_v))
        object.__setattr__(self, "axes", np.vstack((u, v, n)))
        object.__setattr__(self, "half_extents_m", np.array([0.5 * len_u, 0.5 * len_v]))
        object.__setattr__(self, "co_stiffness_q", co_stiffness(stiffness))

    def signed_distance_m(self, point_world_m, radius_m: float = 0.0) -> float:
        """Distance from a point's sphere to the rectangle; negative on the forbidden side."""
        distance = _wall_distances(self.center_m[None], self.axes[None], self.half_extents_m[None],
                                   np.asarray(point_world_m, dtype=float)[None], np.array([radius_m]))[0]
        return float(distance[0])


def _wall_distances(centers_m, axes, half_extents_m, points_m, radii_m):
    """Vectorised over K (wall, point) pairs: signed distances (K,) and, in each wall's
    frame, the unit direction from the wall to the point (K, 3) along which it is pushed.

    Inside the rectangle's extent the direction is the normal (so it never flips on
    crossing the wall); outside, the line from the nearest edge point.
    """
    local = np.einsum("kij,kj->ki", axes, points_m - centers_m)
    lateral = local[:, :2]
    clamped = np.minimum(np.maximum(lateral, -half_extents_m), half_extents_m)
    inside = (clamped == lateral).all(axis=1)
    offset = local.copy()
    offset[:, :2] -= clamped
    edge_distance = np.sqrt((offset * offset).sum(axis=1))
    distance = np.where(inside, local[:, 2], edge_distance) - radii_m
    return distance, local, clamped, inside, edge_distance


def _push_direction_in_wall(local, clamped, inside: bool, edge_distance: float) -> np.ndarray:
    """Unit vector (wall frame) from the wall towards the allowed side for one pair."""
    if inside or edge_distance <= 1e-12:
        return np.array([0.0, 0.0, 1.0])
    offset = local.copy()
    offset[:2] -= clamped
    return offset / edge_distance


@dataclass(slots=True)
class WallPush:
    """One active (wall, point) pair of a tick."""

    wall: str
    point: str
    signed_distance_m: float
    sigma: float
    wrench_in_point: np.ndarray  # eqs. (17)–(18): the attracting spring, subtracted in eq. (2)
    point_index: int


class WallField:
    """All enabled walls acting on their points, evaluated together each tick (eqs. 16–22).

    ``point_names`` fixes the order of the point positions passed to :meth:`evaluate`.
    """

    def __init__(self, walls, point_names, point_radii_m):
        index = {name: i for i, name in enumerate(point_names)}
        pairs = [(w, index[p]) for w in walls if w.enabled for p in w.point_names]
        self.walls = tuple(w for w in walls if w.enabled)
        self.point_names = tuple(point_names)
        self._pair_walls = tuple(w for w, _ in pairs)
        self._pair_points = np.array([i for _, i in pairs], dtype=int)
        self._centers = np.array([w.center_m for w, _ in pairs]).reshape(-1, 3)
        self._axes = np.array([w.axes for w, _ in pairs]).reshape(-1, 3, 3)
        self._half = np.array([w.half_extents_m for w, _ in pairs]).reshape(-1, 2)
        self._activation = np.array([w.activation_distance_m for w, _ in pairs])
        self._radii = np.asarray(point_radii_m, dtype=float)[self._pair_points] if pairs else np.zeros(0)

    @property
    def used_points(self) -> np.ndarray:
        """Indices of the points some enabled wall acts on."""
        return np.unique(self._pair_points)

    def evaluate(self, points_world_m: np.ndarray, rotation_of_point) -> tuple[np.ndarray, list[WallPush]]:
        """(each point's smallest signed distance to an enabled wall — inf for points no wall
        acts on —, the active pairs' pushes).

        ``rotation_of_point(i)`` returns R^0_i of point i (asked only for active pairs).
        """
        point_distances = np.full(len(self.point_names), np.inf)
        if not self._pair_walls:
            return point_distances, []
        distance, local, clamped, inside, edge_distance = _wall_distances(
            self._centers, self._axes, self._half, points_world_m[self._pair_points], self._radii)
        np.minimum.at(point_distances, self._pair_points, distance)
        pushes = []
        for k in np.flatnonzero(distance <= self._activation):
            direction = _push_direction_in_wall(local[k], clamped[k], bool(inside[k]), float(edge_distance[k]))
            wall = self._pair_walls[k]
            point = int(self._pair_points[k])
            field_distance = max(float(distance[k]), wall.saturation_distance_m)
            sigma = repulsive_potential(field_distance, wall.activation_distance_m, wall.gamma)
            # wall frame at the projection, z = normal: R^C_i and p^C_i of eq. (17)
            rotation_point_in_wall = wall.axes @ rotation_of_point(point)
            wrench = translational_spring_wrench(wall.repulsive_stiffness_n_per_m, wall.co_stiffness_q,
                                                 rotation_point_in_wall, direction * field_distance, sigma)
            pushes.append(WallPush(wall.name, self.point_names[point], float(distance[k]), sigma, wrench, point))
        return point_distances, pushes
