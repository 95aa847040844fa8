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
from dataclasses import dataclass

import numpy as np

from .jit import inlined_kernel, kernel
from ..model.robot_state import add_wrench_torque
from ..model.small_linalg import mat3_mul
from .spatial_spring import translational_spring_body_wrench
from .wall_definitions import rectangle_distance, wall_table, walls_from_table
from .wall_potential import push_stiffness_n_per_m, repulsive_potential
from .wall_stiffness_cap import cap_wall_stiffness
from .wall_pairs import (PAIR_ACTIVE, PAIR_COLUMNS, PAIR_DAMPING, PAIR_FORCE_WORLD, PAIR_NORMAL, PAIR_PUSH_SCALE,
                         PAIR_SATURATION, PAIR_SIGMA, PAIR_SIGNED, PAIR_STIFFNESS, PAIR_WRENCH)


@kernel
def evaluate_wall_field(positions_m, rotations, radii_m, acts, table):
    """Every (point, wall) pair at once (eqs. 16–20).

    ``positions_m`` (U × 3) and ``rotations`` (U × 3 × 3) are the world poses of the
    points' frames, ``radii_m`` (U), ``acts`` (U × W, nonzero where wall w acts on point
    u), ``table`` from :func:`.wall_definitions.wall_table`. Returns (signed distances U × W, +inf where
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
    ``points`` a :class:`.tick_inputs.PointTables`, ``table`` from :func:`.wall_definitions.wall_table`,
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
