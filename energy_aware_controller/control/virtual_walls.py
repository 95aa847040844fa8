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

from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .jit import inlined_kernel, kernel
from .loop_stability import WALL_MIN_SHARE, interpolated_bound
from .field_damping import wall_damping_coefficient
from ..model.robot_state import add_wrench_torque, directional_jacobian_row
from ..model.small_linalg import inverse_quadratic_form, mat3_mul
from .spatial_spring import co_stiffness, translational_spring_body_wrench, validated_stiffness
from .wall_pairs import (PAIR_ACTIVE, PAIR_COLUMNS, PAIR_DAMPING, PAIR_FORCE_WORLD, PAIR_NORMAL,  # noqa: F401
                         PAIR_PUSH_SCALE, PAIR_SATURATION, PAIR_SIGMA, PAIR_SIGNED, PAIR_STIFFNESS, PAIR_WRENCH)


@kernel
def repulsive_potential(distance_m, activation_distance_m, gamma):
    """σ(d) of eq. (19); d must be > 0 (callers saturate it)."""
    if distance_m > activation_distance_m:
        return 0.0
    return (1.0 / gamma) * (1.0 / distance_m - 1.0 / activation_distance_m) ** gamma


@kernel
def push_stiffness_n_per_m(distance_m, activation_distance_m, gamma, stiffness_n_per_m):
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


@kernel
def evaluate_wall_field(positions_m, rotations, radii_m, acts, table):
    """Every (point, wall) pair at once (eqs. 16–20).

    ``positions_m`` (U × 3) and ``rotations`` (U × 3 × 3) are the world poses of the
    points' frames, ``radii_m`` (U), ``acts`` (U × W, nonzero where wall w acts on point
    u), ``table`` from :func:`wall_table`. Returns (signed distances U × W, +inf where
    the wall does not act; pair records U × W × PAIR_COLUMNS).

    For an active pair, the wall frame sits at the projection with z along the push
    direction: R^C_i = axes R^0_i and p^C_i = direction · max(d, d_sat) (eq. 17).
    """
    n_points, n_walls = positions_m.shape[0], table.shape[0]
    walls = walls_from_table(table)
    distances = np.full((n_points, n_walls), np.inf)
    pairs = np.zeros((n_points, n_walls, PAIR_COLUMNS))
    direction = np.empty(3)
    for w in range(n_walls):  # each wall's entries once, then every point it acts on
        axes, center, half_extents = walls.axes[w], walls.center_m[w], walls.half_extents_m[w]
        stiffness, co_stiffness_q = walls.repulsive_stiffness_n_per_m[w], walls.co_stiffness_q[w]
        activation, gamma = walls.activation_distance_m[w], walls.gamma[w]
        saturation, damping_ratio = walls.saturation_distance_m[w], walls.damping_ratio[w]
        for u in range(n_points):
            if acts[u, w] == 0:
                continue
            distance, direction[0], direction[1], direction[2] = rectangle_distance(axes, center, half_extents,
                                                                                    positions_m[u])
            signed = distance - radii_m[u]
            distances[u, w] = signed
            record = pairs[u, w]
            # every acting pair: its distance, push direction and saturation distance (the
            # approach braking of field_damping.py acts in front of the zone too)
            record[PAIR_SIGNED] = signed
            record[PAIR_SATURATION] = saturation
            for i in range(3):
                record[PAIR_NORMAL + i] = (axes[0, i] * direction[0] + axes[1, i] * direction[1]
                                           + axes[2, i] * direction[2])
            if signed > activation:
                continue
            field_distance = max(signed, saturation)
            sigma = repulsive_potential(field_distance, activation, gamma)
            record[PAIR_ACTIVE] = 1.0
            record[PAIR_PUSH_SCALE] = 1.0
            record[PAIR_SIGMA] = sigma
            record[PAIR_DAMPING] = damping_ratio
            normal_stiffness = 0.0
            for i in range(3):
                for j in range(3):
                    normal_stiffness += direction[i] * stiffness[i, j] * direction[j]
            record[PAIR_STIFFNESS] = push_stiffness_n_per_m(field_distance, activation, gamma, normal_stiffness)
            rotation_point_in_wall = mat3_mul(axes, rotations[u])
            for i in range(3):
                direction[i] *= field_distance
            translational_spring_body_wrench(stiffness, co_stiffness_q, rotation_point_in_wall, direction,
                                             sigma, record[PAIR_WRENCH:PAIR_WRENCH + 6])
            rotation = rotations[u]
            for i in range(3):
                record[PAIR_FORCE_WORLD + i] = -(rotation[i, 0] * record[PAIR_WRENCH] + rotation[i, 1]
                                                 * record[PAIR_WRENCH + 1] + rotation[i, 2] * record[PAIR_WRENCH + 2])
    return distances, pairs


@kernel
def knee_push_scale(distance_m, activation_distance_m, gamma, stiffness_factor):
    """The factor on the push F(d) = l σ(d) d (eq. 19 along the normal) that caps its slope
    |dF/dd| at ``stiffness_factor`` (≤ 1) times the slope at d (cap 6 of
    :mod:`.loop_stability`).

    The capped field keeps eq. (19)'s shape from the zone's edge down to the knee d_k where
    its slope equals the capped one, and continues linearly from there:
    F_c(d) = F(d_k) + k_c (d_k − d), so it still grows towards the wall. For γ ≥ 1 the
    slope grows monotonically towards the wall and d_k is unique (found by bisection on
    [d, x]; for γ = 1 the slope is the constant l / x and d_k = x). l cancels out.
    Returns F_c(d) / F(d) ∈ (0, 1].
    """
    if not stiffness_factor < 1.0:
        return 1.0
    force = repulsive_potential(distance_m, activation_distance_m, gamma) * distance_m
    slope = push_stiffness_n_per_m(distance_m, activation_distance_m, gamma, 1.0)
    if not (force > 0.0 and slope > 0.0):
        return 1.0
    capped_slope = max(stiffness_factor, 0.0) * slope
    low, high = distance_m, activation_distance_m
    for _ in range(50):
        middle = 0.5 * (low + high)
        if push_stiffness_n_per_m(middle, activation_distance_m, gamma, 1.0) > capped_slope:
            low = middle
        else:
            high = middle
    knee = high
    capped = repulsive_potential(knee, activation_distance_m, gamma) * knee + capped_slope * (knee - distance_m)
    return min(capped / force, 1.0)


@kernel
def cap_pair_stiffness(record, activation_distance_m, gamma, stiffness_factor):
    """Cap 6 of :mod:`.loop_stability` on one active pair's record (from
    :func:`evaluate_wall_field`, its wall's x and γ of eq. 19): the push stiffness times
    ``stiffness_factor`` (≤ 1), the wrench and the force scaled by
    :func:`knee_push_scale` (the field continued linearly beyond its knee)."""
    if not stiffness_factor < 1.0:
        return
    field_distance = max(record[PAIR_SIGNED], record[PAIR_SATURATION])
    scale = knee_push_scale(field_distance, activation_distance_m, gamma, stiffness_factor)
    for i in range(6):
        record[PAIR_WRENCH + i] *= scale
    for i in range(3):
        record[PAIR_FORCE_WORLD + i] *= scale
    record[PAIR_STIFFNESS] *= max(stiffness_factor, 0.0)
    record[PAIR_PUSH_SCALE] = scale


@kernel
def _joint_wall_share(demand, damping, alpha_low, alpha_cap, taken, floor, bound_table, alpha_bound, gain_margin):
    """The largest factor s ∈ (0, 1] on the walls' stiffness of one joint (normalised
    ``demand`` κ_w at s = 1, their damping ``damping`` α_w at s = 1, which goes with √s)
    for which κ_w s ≤ min(stiffness_bound(α_lo + α_w √s), stiffness_bound(α_cap)) / g −
    ``taken``; never below ``floor`` (bisection: the bound grows with the walls' damping)."""
    at_budget = interpolated_bound(alpha_cap, bound_table, alpha_bound)
    room = max(alpha_cap - alpha_low, 0.0)

    def fits(s):
        alpha = alpha_low + min(damping * np.sqrt(s), room)
        return demand * s <= min(interpolated_bound(alpha, bound_table, alpha_bound), at_budget) / gain_margin - taken

    if fits(1.0):
        return 1.0
    low, high = 0.0, 1.0
    for _ in range(40):
        middle = 0.5 * (low + high)
        if fits(middle):
            low = middle
        else:
            high = middle
    return min(max(low, floor), 1.0)


@inlined_kernel
def cap_wall_stiffness(pairs, table, jacobian_world, point_supports, positions_m, budget, settings):
    """Cap 6 of :mod:`.loop_stability`: the walls' push stiffness within each joint's
    stiffness budget, in place on the active pairs of ``pairs`` (from
    :func:`evaluate_wall_field`, ``table`` its wall table; ``point_supports`` the joints
    moving each used point). Returns the number of pairs capped.

    Pair p pushing its point along n loads joint i with the stiffness k_p r_i², r =
    nᵀ J_v(p) (k_p = |dF/dd|, eq. 19's slope), normalised κ = k Δt² / m_i
    (``budget.inertia`` m_i, ``budget.period_s`` Δt), and with its damping 2 ζ √(k_p m_p)
    r_i² (:mod:`.field_damping`, m_p = 1 / (r M⁻¹ rᵀ) from ``budget.mass_factor``, the
    Cholesky factor of M). Joint i allows the walls, together,
    ``min(stiffness_bound(α_lo + α_w), stiffness_bound(α_cap)) / g`` less what the spring
    (``budget.spring_kappa``) and the joint-limit field (``budget.joint_limit_kappa``)
    take: α_lo the joint's damping before the walls' (``damping_budget`` − ``remaining``),
    α_w the walls' own damping (which grows as √k), and never less than ``WALL_MIN_SHARE``
    of ``budget.stiffness_budget`` (the budget at the damping before the fields): a wall
    always pushes. Where the pairs on a joint ask for more, each is scaled by the joint's
    share (the smallest share over the joints it loads) through :func:`cap_pair_stiffness`.
    ``budget`` is a :class:`.loop_stability.JointBudget`, ``settings`` a
    :class:`.tick_inputs.TickSettings`.
    """
    inertia, period_s, mass_factor = budget.inertia, budget.period_s, budget.mass_factor
    walls = walls_from_table(table)
    n = inertia.shape[0]
    n_used, n_walls = pairs.shape[0], pairs.shape[1]
    rows = np.zeros((n_used, n_walls, n))
    demand = np.zeros(n)
    damping = np.zeros(n)
    loaded = np.empty((n_used * n_walls, 2), dtype=np.int64)  # (u, w) of the pairs with a stiffness
    active = 0
    for u in range(n_used):
        for w in range(n_walls):
            record = pairs[u, w]
            if record[PAIR_ACTIVE] == 0.0 or not record[PAIR_STIFFNESS] > 0.0:
                continue
            loaded[active, 0], loaded[active, 1] = u, w
            active += 1
            row = rows[u, w]
            directional_jacobian_row(jacobian_world, point_supports[u], positions_m[u],
                                     record[PAIR_NORMAL:PAIR_NORMAL + 3], row)
            coefficient = wall_damping_coefficient(inverse_quadratic_form(mass_factor, row), record[PAIR_STIFFNESS],
                                                   record[PAIR_DAMPING])
            for i in range(n):
                demand[i] += record[PAIR_STIFFNESS] * row[i] * row[i] * period_s * period_s / inertia[i]
                damping[i] += coefficient * row[i] * row[i] * period_s / inertia[i]
    if active == 0:
        return 0
    share = np.ones(n)
    for i in range(n):
        if demand[i] > 0.0:
            share[i] = _joint_wall_share(demand[i], damping[i],
                                         (budget.damping_budget[i] - budget.remaining[i]) * period_s / inertia[i],
                                         budget.alpha_cap, budget.spring_kappa[i] + budget.joint_limit_kappa[i],
                                         WALL_MIN_SHARE * budget.stiffness_budget[i] / demand[i],
                                         budget.bound_table, settings.velocity_feedback_bound,
                                         settings.stability_gain_margin)
    capped = 0
    for k in range(active):
        u, w = loaded[k, 0], loaded[k, 1]
        factor = 1.0
        for i in range(n):
            if rows[u, w, i] != 0.0:
                factor = min(factor, share[i])
        if factor < 1.0:
            cap_pair_stiffness(pairs[u, w], walls.activation_distance_m[w], walls.gamma[w], factor)
            capped += 1
    return capped


WallFieldTick = namedtuple("WallFieldTick", (
    "positions_m",        # U × 3: the used points' world positions
    "distances_m",        # U × W: signed distances, +inf where the wall does not act
    "pairs",              # U × W × PAIR_COLUMNS: the pair records (wall_pairs.py)
    "point_distances_m",  # per configured point: its smallest distance, +inf where no wall acts
    "min_distance_m",     # the smallest of them
    "active_pairs",       # pairs within their wall's activation distance
    "capped_pairs",       # active pairs whose push cap 6 reduced
))
WallFieldTick.__doc__ = "What the wall field of one tick computed (:func:`add_wall_field`)."


@inlined_kernel
def add_wall_field(point_frames_world, points, table, jacobian_world, point_supports, settings, budget, torque_out):
    """τ_CC of eqs. (16)–(22) *added* to ``torque_out`` (eq. 2 subtracts it): every used
    point, every enabled wall acting on it, the push capped for the loop's stability (cap 6
    of :mod:`.loop_stability`, when ``budget.capped``), each active pair's attracting
    spring wrench (eqs. 17–18) mapped through the point's Jacobian transpose.

    ``point_frames_world`` (U × 4 × 4) are the world poses of the used points' link frames,
    ``points`` a :class:`.tick_inputs.PointTables`, ``table`` from :func:`wall_table`,
    ``point_supports`` the joints moving each point, ``settings`` a
    :class:`.tick_inputs.TickSettings`, ``budget`` a :class:`.loop_stability.JointBudget`.
    Returns a :class:`WallFieldTick`."""
    n_used = points.indices.shape[0]
    offsets = points.offsets_in_link_m
    positions = np.empty((n_used, 3))
    rotations = np.empty((n_used, 3, 3))
    for u in range(n_used):
        frame = point_frames_world[u]
        for i in range(3):
            positions[u, i] = frame[i, 3] + frame[i, 0] * offsets[u, 0] + frame[i, 1] * offsets[u, 1] \
                + frame[i, 2] * offsets[u, 2]
            for j in range(3):
                rotations[u, i, j] = frame[i, j]
    distances, pairs = evaluate_wall_field(positions, rotations, points.radii_m, points.wall_acts, table)
    capped_pairs = 0
    if budget.capped:
        capped_pairs = cap_wall_stiffness(pairs, table, jacobian_world, point_supports, positions, budget, settings)
    active_pairs = 0
    force_world = np.empty(3)
    moment_world = np.empty(3)
    for u in range(n_used):
        for w in range(pairs.shape[1]):
            record = pairs[u, w]
            if record[PAIR_ACTIVE] == 0.0:
                continue
            active_pairs += 1
            for i in range(3):
                force_world[i] = 0.0
                moment_world[i] = 0.0
                for k in range(3):
                    force_world[i] += rotations[u, i, k] * record[PAIR_WRENCH + k]
                    moment_world[i] += rotations[u, i, k] * record[PAIR_WRENCH + 3 + k]
            add_wrench_torque(jacobian_world, point_supports[u], positions[u], force_world, moment_world, torque_out)
    point_distances = np.full(points.count, np.inf)
    for u in range(n_used):
        smallest = np.inf
        for w in range(distances.shape[1]):
            smallest = min(smallest, distances[u, w])
        point_distances[points.indices[u]] = smallest
    min_distance = np.inf
    for i in range(points.count):
        min_distance = min(min_distance, point_distances[i])
    return WallFieldTick(positions, distances, pairs, point_distances, min_distance, active_pairs, capped_pairs)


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

    ``point_names`` fixes the point order; :attr:`used_points` are the indices of the
    points some enabled wall acts on, in that order (the rows of :attr:`acts`).
    """

    def __init__(self, walls, point_names, point_radii_m):
        self.walls = tuple(w for w in walls if w.enabled)
        self.point_names = tuple(point_names)
        index = {name: i for i, name in enumerate(point_names)}
        used = sorted({index[p] for w in self.walls for p in w.point_names})
        self.used_points = np.array(used, dtype=np.int64)
        self.table = wall_table(self.walls)
        self.acts = np.array([[self.point_names[u] in w.point_names for w in self.walls] for u in used],
                             dtype=np.float64).reshape(len(used), len(self.walls))
        self.radii_m = np.asarray(point_radii_m, dtype=float)[self.used_points]

    def evaluate(self, used_positions_m: np.ndarray, rotation_of_point) -> tuple[np.ndarray, list[WallPush]]:
        """(smallest signed distance of each used point to an enabled wall acting on it,
        the active pairs' pushes).

        ``used_positions_m`` are the world positions of :attr:`used_points` (U × 3);
        ``rotation_of_point(i)`` returns R^0_i of point i.
        """
        if not self.used_points.size:
            return np.zeros(0), []
        rotations = np.array([rotation_of_point(int(i)) for i in self.used_points], dtype=float)
        distances, pairs = evaluate_wall_field(np.asarray(used_positions_m, dtype=float), rotations,
                                               self.radii_m, self.acts, self.table)
        pushes = []
        for u, w in np.argwhere(pairs[:, :, PAIR_ACTIVE] > 0.0):
            record = pairs[u, w]
            point = int(self.used_points[u])
            pushes.append(WallPush(
                self.walls[w].name, self.point_names[point], float(record[PAIR_SIGNED]), float(record[PAIR_SIGMA]),
                record[PAIR_WRENCH:PAIR_WRENCH + 6].copy(), point, record[PAIR_NORMAL:PAIR_NORMAL + 3].copy(),
                float(record[PAIR_STIFFNESS]), float(record[PAIR_DAMPING])))
        return distances.min(axis=1), pushes
