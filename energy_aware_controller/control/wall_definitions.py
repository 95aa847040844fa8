"""The virtual walls' definitions: constrained points, rectangular walls (eq. 19's C_j),
their table for the kernels and the distance from a point to a wall's rectangle."""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .jit import inlined_kernel, kernel
from .spatial_spring import co_stiffness, validated_stiffness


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
        distance, _, _, _ = table_rectangle_distance(wall_table([self]), 0, np.asarray(point_world_m, dtype=float))
        return float(distance) - radius_m


# The walls' parameters as one array for the kernels: wall w is table[w], 12 rows of 3:
_AXES = 0          # rows 0-2: u, v, n (n towards the allowed side)
_CENTER = 3
_EXTENT = 4        # half extent along u, along v, activation distance x
_FIELD = 5         # γ, saturation distance, damping ratio ζ
_L = 6             # rows 6-8: L
_Q = 9             # rows 9-11: Q = ½ tr(L) I − L
WALL_TABLE_ROWS = 12


def wall_table(walls) -> np.ndarray:
    """The kernels' table of ``walls`` (see the row layout above)."""
    table = np.zeros((len(walls), WALL_TABLE_ROWS, 3))
    for w, wall in enumerate(walls):
        table[w, _AXES:_AXES + 3] = wall.axes
        table[w, _CENTER] = wall.center_m
        table[w, _EXTENT] = (*wall.half_extents_m, wall.activation_distance_m)
        table[w, _FIELD] = (wall.gamma, wall.saturation_distance_m, wall.damping_ratio)
        table[w, _L:_L + 3] = wall.repulsive_stiffness_n_per_m
        table[w, _Q:_Q + 3] = wall.co_stiffness_q
    return table


WallTables = namedtuple("WallTables", (
    "axes",                          # W × 3 × 3: rows u, v, n (n towards the allowed side)
    "center_m",                      # W × 3
    "half_extents_m",                # W × 2: along u, along v
    "activation_distance_m",         # x of eq. (19)
    "gamma",                         # γ of eq. (19)
    "saturation_distance_m",
    "damping_ratio",                 # ζ of the field damping along the push
    "repulsive_stiffness_n_per_m",   # W × 3 × 3: L of eq. (17)
    "co_stiffness_q",                # W × 3 × 3: Q = ½ tr(L) I − L
))
WallTables.__doc__ = "The walls' parameters by name inside the kernels: views of a :func:`wall_table`."


@inlined_kernel
def walls_from_table(table):
    """The :class:`WallTables` of a :func:`wall_table` (views, no copies)."""
    return WallTables(table[:, _AXES:_AXES + 3], table[:, _CENTER], table[:, _EXTENT, :2], table[:, _EXTENT, 2],
                      table[:, _FIELD, 0], table[:, _FIELD, 1], table[:, _FIELD, 2], table[:, _L:_L + 3],
                      table[:, _Q:_Q + 3])


@inlined_kernel
def rectangle_distance(axes, center_m, half_extents_m, point_world_m):
    """Signed distance from a point to the rectangle of one wall (its :class:`WallTables`
    entries: axes, center, half extents), and the unit direction from the nearest
    rectangle point to it, in the wall frame.

    Inside the rectangle's lateral extent it is the normal coordinate (negative on the
    forbidden side; direction = the normal, so the field never flips); beyond an edge,
    the Euclidean distance to the nearest edge point. Returns (distance, dx, dy, dz).
    """
    rel0 = point_world_m[0] - center_m[0]
    rel1 = point_world_m[1] - center_m[1]
    rel2 = point_world_m[2] - center_m[2]
    lu = axes[0, 0] * rel0 + axes[0, 1] * rel1 + axes[0, 2] * rel2
    lv = axes[1, 0] * rel0 + axes[1, 1] * rel1 + axes[1, 2] * rel2
    ln = axes[2, 0] * rel0 + axes[2, 1] * rel1 + axes[2, 2] * rel2
    excess_u = max(abs(lu) - half_extents_m[0], 0.0)
    excess_v = max(abs(lv) - half_extents_m[1], 0.0)
    excess_sq = excess_u * excess_u + excess_v * excess_v
    if excess_sq == 0.0:
        return ln, 0.0, 0.0, 1.0
    distance = np.sqrt(excess_sq + ln * ln)
    return distance, np.sign(lu) * excess_u / distance, np.sign(lv) * excess_v / distance, ln / distance


@kernel
def table_rectangle_distance(table, w, point_world_m):
    """:func:`rectangle_distance` of wall ``w`` of a :func:`wall_table` (one compiled call
    on arrays, for callers outside the kernels)."""
    walls = walls_from_table(table)
    return rectangle_distance(walls.axes[w], walls.center_m[w], walls.half_extents_m[w], point_world_m)
