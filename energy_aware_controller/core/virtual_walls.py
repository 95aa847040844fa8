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


def push_stiffness_n_per_m(distance_m: float, activation_distance_m: float, gamma: float,
                           stiffness_n_per_m: float) -> float:
    """|dF/dd| of the push F(d) = l σ(d) d along the normal: l |(1/γ) u^γ − u^(γ−1)/d|,
    u = 1/d − 1/x (for the field damping, :mod:`.field_damping`)."""
    if distance_m > activation_distance_m:
        return 0.0
    u = 1.0 / distance_m - 1.0 / activation_distance_m
    return stiffness_n_per_m * abs(u ** gamma / gamma - u ** (gamma - 1.0) / distance_m)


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
    damping_ratio: float = 0.0  # ζ of the field damping along the normal (field_damping.py); 0 = the paper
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
        if not (np.isfinite(self.damping_ratio) and 0.0 <= self.damping_ratio <= 10.0):
            raise ConfigError(f"wall {self.name!r}: damping_ratio must be in [0, 10], got {self.damping_ratio!r}")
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
        local = self.axes @ (np.asarray(point_world_m, dtype=float) - self.center_m)
        distance, _, _ = _rectangle_distance(local, self.half_extents_m)
        return float(distance) - radius_m


def _rectangle_distance(local, half_extents_m):
    """Signed distance from points given in a wall's frame (..., 3) to its rectangle.

    Inside the rectangle's lateral extent it is the normal coordinate (negative on the
    forbidden side); outside, the Euclidean distance to the nearest edge point.
    Returns (distance, squared lateral excess, lateral excess (..., 2)).
    """
    lateral = local[..., :2]
    excess = np.maximum(np.abs(lateral) - half_extents_m, 0.0)
    excess_sq = (excess * excess).sum(axis=-1)
    normal = local[..., 2]
    distance = np.where(excess_sq == 0.0, normal, np.sqrt(excess_sq + normal * normal))
    return distance, excess_sq, excess


@dataclass(slots=True)
class WallPush:
    """One active (wall, point) pair of a tick."""

    wall: str
    point: str
    signed_distance_m: float
    sigma: float
    wrench_in_point: np.ndarray  # eqs. (17)–(18): the attracting spring, subtracted in eq. (2)
    point_index: int
    normal_world: np.ndarray     # unit vector from the wall towards the allowed side, at the point
    stiffness_n_per_m: float     # |dF/dd| of the push along that direction
    damping_ratio: float


class WallField:
    """All enabled walls acting on their points, evaluated together each tick (eqs. 16–22).

    Distances are computed on a dense (point, wall) grid with one matrix product (pairs
    a wall does not act on are masked with +inf); only the active pairs then build
    their spring. ``point_names`` fixes the point order; :attr:`used_points` are the
    indices whose positions :meth:`evaluate` needs, in that order.
    """

    def __init__(self, walls, point_names, point_radii_m):
        self.walls = tuple(w for w in walls if w.enabled)
        self.point_names = tuple(point_names)
        index = {name: i for i, name in enumerate(point_names)}
        used = sorted({index[p] for w in self.walls for p in w.point_names})
        self.used_points = np.array(used, dtype=int)
        n_used, n_walls = len(used), len(self.walls)
        if not n_used:
            return
        self._stacked_axes_t = np.vstack([w.axes for w in self.walls]).T               # 3 × 3W
        self._stacked_offsets = np.concatenate([w.axes @ w.center_m for w in self.walls])  # 3W
        self._half = np.array([w.half_extents_m for w in self.walls])                   # W × 2
        acts = np.array([[self.point_names[u] in w.point_names for w in self.walls] for u in used])
        self._mask = np.where(acts, 0.0, np.inf)                                        # U × W
        self._radii = np.asarray(point_radii_m, dtype=float)[self.used_points][:, None]  # U × 1
        self._activation = np.array([w.activation_distance_m for w in self.walls])      # W
        self._shape = (n_used, n_walls, 3)

    def evaluate(self, used_positions_m: np.ndarray, rotation_of_point) -> tuple[np.ndarray, list[WallPush]]:
        """(smallest signed distance of each used point to an enabled wall acting on it,
        the active pairs' pushes).

        ``used_positions_m`` are the world positions of :attr:`used_points` (U × 3);
        ``rotation_of_point(i)`` returns R^0_i of point i (asked only for active pairs).
        """
        if not self.used_points.size:
            return np.zeros(0), []
        local = (used_positions_m @ self._stacked_axes_t - self._stacked_offsets).reshape(self._shape)
        distance, excess_sq, excess = _rectangle_distance(local, self._half)
        distance = distance - self._radii + self._mask
        pushes = []
        for u, w in np.argwhere(distance <= self._activation):
            wall = self.walls[w]
            point = int(self.used_points[u])
            signed = float(distance[u, w])
            if excess_sq[u, w] == 0.0:  # inside the extent: along the normal, never flips
                direction = np.array([0.0, 0.0, 1.0])
            else:  # beyond an edge: from the nearest edge point
                offset = np.append(np.sign(local[u, w, :2]) * excess[u, w], local[u, w, 2])
                direction = offset / np.sqrt(excess_sq[u, w] + local[u, w, 2] ** 2)
            field_distance = max(signed, wall.saturation_distance_m)
            sigma = repulsive_potential(field_distance, wall.activation_distance_m, wall.gamma)
            # wall frame at the projection, z = normal: R^C_i and p^C_i of eq. (17)
            rotation_point_in_wall = wall.axes @ rotation_of_point(point)
            wrench = translational_spring_wrench(wall.repulsive_stiffness_n_per_m, wall.co_stiffness_q,
                                                 rotation_point_in_wall, direction * field_distance, sigma)
            normal_stiffness = float(direction @ wall.repulsive_stiffness_n_per_m @ direction)
            pushes.append(WallPush(
                wall.name, self.point_names[point], signed, sigma, wrench, point, wall.axes.T @ direction,
                push_stiffness_n_per_m(field_distance, wall.activation_distance_m, wall.gamma, normal_stiffness),
                wall.damping_ratio))
        return distance.min(axis=1), pushes
