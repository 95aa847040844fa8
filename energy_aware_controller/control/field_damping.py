"""Damping inside the constraint fields — an extension to the paper, off with ζ = 0.

The repulsive fields of eqs. (16)–(24) are springs that stiffen without bound towards
a wall or a limit; the paper adds no damping of their own (only B_init in joint space),
and on an arm with little friction a link that enters a field fast rings against it.
Here each active field gets the damping of a mass–spring system with ratio ζ:

* a joint in its limit zone: ``τ_i = −2 ζ √(k_i M_ii) q̇_i`` with ``k_i = |dτ_JLA/dq_i|``
  and ``M_ii`` the joint's inertia (others held: an upper bound, so at least ζ);
* a point in a wall's zone, along the push direction n: ``F = −2 ζ √(k m) (n·v) n``
  with ``k = |dF/dd|`` of the push, ``m = 1/(nᵀ J_v M⁻¹ J_vᵀ n)`` the arm's effective
  mass at the point along n, ``v = J_v q̇``; ``τ = J_vᵀ F``.

* a joint faster than its soft velocity limit ``v_soft = f · v_max`` (the URDF's
  data-sheet velocity): ``τ_i = −d_i (q̇_i − clip(q̇_i, ±v_soft))`` — the energy budget
  alone lets a light joint (A3, the wrist) spin past what the robot's own safety
  accepts.

* a point approaching a wall faster than it could still stop before the wall's
  saturation distance d_s at a deceleration a (``wall_approach.deceleration_m_per_s2``),
  anywhere in front of the wall, not only in its zone: with the approach speed
  ``v = −n·J_v q̇`` and the allowed ``v_a(d) = √(2 a max(d − d_s, 0))``, the excess is
  braked along n by ``F = (m / τ) (v − v_a)`` (m as above, τ =
  ``wall_approach.time_constant_s``): a shove that lets a compliant arm pick up speed
  far from a wall meets a field that has room to stop it, where the zone of eq. (19)
  alone (a few cm) cannot within the torque limits.

In the tick these gains share each joint's stability budget with B_init and β
(:mod:`.loop_stability`): the joint-limit damping first, then the walls' and the
velocity limits' together, scaled down when they would exceed it.

All only dissipate (``τᵀ q̇ ≤ 0``), so they never add energy.
"""
from __future__ import annotations

import numpy as np

from .jit import inlined_kernel, kernel
from ..model.robot_state import directional_jacobian_row
from ..model.small_linalg import inverse_quadratic_form
from .wall_pairs import PAIR_ACTIVE, PAIR_DAMPING, PAIR_NORMAL, PAIR_SATURATION, PAIR_SIGNED, PAIR_STIFFNESS

# Below this nᵀ J_v M⁻¹ J_vᵀ n (1/kg) the point cannot move along n: no damping.
_MIN_MOBILITY = 1e-12


@kernel
def add_joint_limit_damping(stiffness_nm_per_rad, mass_diagonal, dq_rad_per_s, damping_ratio, torque_out):
    """``torque_out += −2 ζ √(k_i M_ii) q̇_i`` (zero where the stiffness is zero)."""
    for i in range(dq_rad_per_s.shape[0]):
        torque_out[i] -= 2.0 * damping_ratio * np.sqrt(stiffness_nm_per_rad[i] * mass_diagonal[i]) * dq_rad_per_s[i]


@kernel
def wall_damping_coefficient(mobility, stiffness_n_per_m, damping_ratio):
    """``2 ζ √(k m)`` (N s/m) of a wall field's damping along its push, ``mobility`` = 1/m
    = row M⁻¹ rowᵀ (0 where the point cannot move along the push)."""
    if mobility <= _MIN_MOBILITY:
        return 0.0
    return 2.0 * damping_ratio * np.sqrt(stiffness_n_per_m / mobility)


@kernel
def allowed_approach_speed_m_per_s(distance_m, stop_distance_m, deceleration_m_per_s2):
    """``√(2 a max(d − d_s, 0))``: the speed towards a wall from which a deceleration a
    stops the point at d_s."""
    return np.sqrt(2.0 * deceleration_m_per_s2 * max(distance_m - stop_distance_m, 0.0))


@kernel
def approach_braking_gain(mobility, time_constant_s):
    """``m / τ`` (N s/m) of the approach braking, ``mobility`` = 1/m (0 where the point
    cannot move along the push)."""
    if mobility <= _MIN_MOBILITY:
        return 0.0
    return 1.0 / (mobility * time_constant_s)


@kernel
def add_wall_damping(row, mobility, stiffness_n_per_m, dq_rad_per_s, damping_ratio, torque_out):
    """``torque_out += −2 ζ √(k m) (row·q̇) row`` for ``row`` = nᵀ J_v and ``mobility`` = 1/m
    = row M⁻¹ rowᵀ."""
    damping = wall_damping_coefficient(mobility, stiffness_n_per_m, damping_ratio)
    if damping == 0.0:
        return
    speed = 0.0
    for i in range(row.shape[0]):
        speed += row[i] * dq_rad_per_s[i]
    for i in range(row.shape[0]):
        torque_out[i] -= damping * speed * row[i]


@kernel
def add_velocity_limit_damping(dq_rad_per_s, soft_limit_rad_per_s, gain_nms_per_rad, torque_out):
    """``torque_out += −d_i (q̇_i − clip(q̇_i, ±v_soft))``; True when a joint exceeds its limit."""
    exceeded = False
    for i in range(dq_rad_per_s.shape[0]):
        excess = dq_rad_per_s[i] - min(max(dq_rad_per_s[i], -soft_limit_rad_per_s[i]), soft_limit_rad_per_s[i])
        if excess != 0.0:
            torque_out[i] -= gain_nms_per_rad[i] * excess
            exceeded = True
    return exceeded


@inlined_kernel
def add_budgeted_joint_limit_damping(stiffness_nm_per_rad, mass_diagonal, dq_rad_per_s, damping_ratio, remaining,
                                     torque_out):
    """The joint-limit field's damping in the tick: ``torque_out −= g_i q̇_i`` with
    ``g_i = min(2 ζ √(k_i M_ii), remaining_i)``, the gain taken from each joint's
    ``remaining`` stability budget (:mod:`.loop_stability`; first of the field dampings)."""
    if not damping_ratio > 0.0:
        return
    for i in range(dq_rad_per_s.shape[0]):
        if stiffness_nm_per_rad[i] > 0.0:
            gain = min(2.0 * damping_ratio * np.sqrt(stiffness_nm_per_rad[i] * mass_diagonal[i]), remaining[i])
            torque_out[i] -= gain * dq_rad_per_s[i]
            remaining[i] -= gain


@inlined_kernel
def add_wall_and_velocity_damping(walls, jacobian_world, point_supports, dq_rad_per_s, soft_limit_rad_per_s,
                                  velocity_gain_nms_per_rad, settings, budget, torque_out):
    """The walls' damping along their push (active pairs), their approach braking (every
    pair a wall acts on) and the soft velocity limits, *added* to ``torque_out`` — together
    scaled down to fit what is left of each joint's stability budget.

    ``walls`` is the tick's :class:`.virtual_walls.WallFieldTick`, ``point_supports`` the
    joints moving each used point, ``settings`` a :class:`.tick_inputs.TickSettings`,
    ``budget`` a :class:`.loop_stability.JointBudget` (read: ``remaining`` is what the
    joint-limit damping left). Returns (the number of braking pairs, the gain taken per
    joint, N m s/rad: what β's cap has to leave, :mod:`.damping_injection`)."""
    n = dq_rad_per_s.shape[0]
    shared_damping = np.zeros(n)   # the damping torque, before the budget
    shared_gain = np.zeros(n)      # the gain on each joint's own velocity (N m s/rad)
    braking_pairs = 0
    braking = settings.approach_deceleration_m_per_s2 > 0.0 and budget.positive_definite
    mass_factor = budget.mass_factor
    positions, distances, pairs = walls.positions_m, walls.distances_m, walls.pairs
    row = np.empty(n)
    for u in range(pairs.shape[0]):
        for w in range(pairs.shape[1]):
            record = pairs[u, w]
            if braking and distances[u, w] < np.inf:
                # the speed towards the wall beyond what the deceleration can still stop
                # before the saturation distance
                directional_jacobian_row(jacobian_world, point_supports[u], positions[u],
                                         record[PAIR_NORMAL:PAIR_NORMAL + 3], row)
                approach = 0.0
                for i in range(n):
                    approach -= row[i] * dq_rad_per_s[i]
                excess = approach - allowed_approach_speed_m_per_s(record[PAIR_SIGNED], record[PAIR_SATURATION],
                                                                   settings.approach_deceleration_m_per_s2)
                if excess > 0.0:
                    gain = approach_braking_gain(inverse_quadratic_form(mass_factor, row),
                                                 settings.approach_time_constant_s)
                    if gain > 0.0:
                        braking_pairs += 1
                        for i in range(n):
                            shared_damping[i] += gain * excess * row[i]
                            shared_gain[i] += gain * row[i] * row[i]
            if record[PAIR_ACTIVE] == 0.0:
                continue
            if record[PAIR_DAMPING] > 0.0 and budget.positive_definite:
                directional_jacobian_row(jacobian_world, point_supports[u], positions[u],
                                         record[PAIR_NORMAL:PAIR_NORMAL + 3], row)
                coefficient = wall_damping_coefficient(inverse_quadratic_form(mass_factor, row),
                                                       record[PAIR_STIFFNESS], record[PAIR_DAMPING])
                speed = 0.0
                for i in range(n):
                    speed += row[i] * dq_rad_per_s[i]
                for i in range(n):
                    shared_damping[i] -= coefficient * speed * row[i]
                    shared_gain[i] += coefficient * row[i] * row[i]
    if settings.velocity_limits_enabled:
        limit_torque = np.zeros(n)
        add_velocity_limit_damping(dq_rad_per_s, soft_limit_rad_per_s, velocity_gain_nms_per_rad, limit_torque)
        for i in range(n):
            if limit_torque[i] != 0.0:
                shared_damping[i] += limit_torque[i]
                shared_gain[i] += velocity_gain_nms_per_rad[i]
    remaining = budget.remaining
    shared_scale = 1.0
    for i in range(n):
        if shared_gain[i] > remaining[i]:
            shared_scale = min(shared_scale, remaining[i] / shared_gain[i])
    taken = np.empty(n)
    for i in range(n):
        torque_out[i] += shared_scale * shared_damping[i]
        taken[i] = shared_scale * shared_gain[i]
    return braking_pairs, taken


def wall_damping_torque_nm(jacobian_linear_world: np.ndarray, normal_world: np.ndarray,
                           stiffness_n_per_m: float, inverse_mass: np.ndarray, dq_rad_per_s: np.ndarray,
                           damping_ratio: float) -> np.ndarray:
    """τ of one wall field's damping at one point (see the module docstring)."""
    row = np.asarray(normal_world, dtype=float) @ jacobian_linear_world     # nᵀ J_v
    torque = np.zeros(len(dq_rad_per_s))
    add_wall_damping(row, float(row @ inverse_mass @ row), float(stiffness_n_per_m),
                     np.asarray(dq_rad_per_s, dtype=float), float(damping_ratio), torque)
    return torque
