"""The walls' push stiffness within each joint's stiffness budget (cap 6 of :mod:`.loop_stability`)."""
from __future__ import annotations

import numpy as np

from .jit import inlined_kernel, kernel
from .loop_stability import WALL_MIN_SHARE, interpolated_bound
from .field_damping import wall_damping_coefficient
from ..model.robot_state import directional_jacobian_row
from ..model.small_linalg import inverse_quadratic_form
from .wall_definitions import walls_from_table
from .wall_potential import push_stiffness_n_per_m, repulsive_potential
from .wall_pairs import (PAIR_ACTIVE, PAIR_DAMPING, PAIR_FORCE_WORLD, PAIR_NORMAL, PAIR_PUSH_SCALE, PAIR_SATURATION,
                         PAIR_SIGNED, PAIR_STIFFNESS, PAIR_WRENCH)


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
    :func:`.virtual_walls.evaluate_wall_field`, its wall's x and γ of eq. 19): the push stiffness times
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
    :func:`.virtual_walls.evaluate_wall_field`, ``table`` its wall table; ``point_supports`` the joints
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
