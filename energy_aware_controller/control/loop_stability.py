"""Stability of the sampled, delayed control loop: the bounds every feedback gain is capped by.

An addition to the paper, which states its law in continuous time. A digital loop that
samples every Δt and whose command acts d ticks after the state it answers (d = 0: the
sim's lockstep; d = 1: a real-time loop whose answer lands after the next state, FRI's
one-cycle turnaround) turns every term of eq. (2) that feeds back q̇ or q into a delayed
difference equation. Per joint, with m the inertia the joint shows (``1 / (M⁻¹)_ii``:
every other joint free, the lightest it can be; M includes the rotor inertia), b the sum
of every velocity-feedback gain acting on it and k the sum of every position-feedback
gain, the plant integrated as MuJoCo and a drive do (semi-implicit Euler)::

    v[j+1] = v[j] − (Δt / m) (b v[j−d] + k x[j−d]),     x[j+1] = x[j] + Δt v[j+1]

In normalised gains ``α = b Δt / m`` and ``κ = k Δt² / m`` its characteristic polynomial is

    z^d (z − 1)² + α (z − 1) + κ z = 0.

* **Velocity feedback alone** (κ = 0; the root z = 1 is the free position, not a mode
  that grows): ``z^d (z − 1) + α = 0`` is stable iff ``0 < α < 2 sin(π / (2 (2d + 1)))``
  (:func:`velocity_feedback_bound`): 2 for d = 0, 1 for d = 1, 0.618 for d = 2, 0.445
  for d = 3. The velocity-feedback terms are B_init, β B (eqs. 13–15), the field
  damping of the wall and joint-limit zones and the soft velocity limits
  (:mod:`.field_damping`); their sum is what counts.
* **With position feedback** the largest stable κ depends on α
  (:func:`stiffness_bound`): ``κ < 4 − 2α`` for d = 0, ``κ < α (1 − α)`` for d = 1;
  for d = 2, 3 it is computed from the polynomial's roots (a table over α). A stiffness
  needs damping once the loop is delayed: with d ≥ 1 an undamped spring is unstable.

The caps (applied per tick by the tick kernel, :mod:`.tick_kernel`), with a gain margin
``g`` (``stability_gain_margin``, default 2):

1. the sum of the velocity-feedback gains of each joint stays ≤ ``α_cap m / Δt`` with
   ``α_cap = velocity_feedback_bound(d) / g``. The budget is spent in this order: B_init
   (capped to ``B_INIT_SHARE`` = half the budget, so the fields always have some), the
   joint-limit field's damping, the wall fields'
   damping, their approach braking and the soft velocity limits (scaled down together),
   then β above 1 (eq.
   (15)'s β is held lower and the motion torque scaled so the power still equals P_max,
   :mod:`.damping_injection`);
2. the joint-limit field's stiffness |dτ_JLA/dq| stays ≤ ``κ_cap m / Δt²`` with
   ``κ_cap = min(stiffness_bound(α_lo, d), stiffness_bound(α_cap, d)) / g``, α_lo the
   joint's damping without β (:func:`stiffness_bound` is unimodal in α, so the smaller
   end value bounds it over the whole range the caps allow); beyond that slope the
   field continues linearly (:mod:`.joint_limit_field`), in what the spring leaves;
3. the spatial spring's joint stiffness (bounded by ``λ_max(K_t) |J_v,i|² + λ_max(K_r)
   |J_ω,i|² + 2 σ_max(K_c) |J_v,i| |J_ω,i|`` at the flange) takes at most
   ``SPRING_SHARE`` of each joint's stiffness budget: the whole spring is scaled down
   (like λ) by the factor its most constrained joint allows (the light wrist with 2–3
   ticks of delay: Table I's K_r = 100 N m/rad on ~10⁻³ kg m² is beyond the bound).

4. λ of eq. (12) and the motion torque's scale at the power cap (:mod:`.damping_injection`)
   depend on q̇ (through T and τ_Mᵀq̇): switched at every tick they are a velocity feedback
   of very high gain (the power cap's scale ~ |τ_M|² / P_max), which with one tick of delay
   rings, e.g. a wrist joint in its limit field at ~80 Hz with the command swinging
   ±5 N m as the cap engages and releases with the direction of q̇. Both fall at once (the
   energy and power bounds hold at every tick) and rise at most ``scale_rise_per_s`` · Δt
   per tick.

5. β of eq. (15) and the power-cap scale of the motion torque jumped at once make a
   relaxation oscillator even so: the scale falls at once when the power passes P_max,
   the arm slows, the scale climbs back at the rise limit and the power passes P_max
   again; with one tick of delay a wrist joint in its limit field rang at ~55 Hz with
   ±1 N m for seconds. Both move towards their eq. (15) values by at most
   ``power_cap_rate_per_s`` · Δt per tick, both ways (β within its cap 1), so the power
   may exceed P_max for a few ms; λ, which bounds the stored energy, still falls at once.

6. the walls' push stiffness (eq. 19's slope |dF/dd| = l u^(γ−1) (1/d − u/γ), u = 1/d − 1/x,
   which grows without bound towards the wall: ~2·10⁵ N/m at 5 mm for Table I's l = 10 N/m)
   loads joint i with k r_i² (r = nᵀ J_v at the point, summed over the active pairs). The
   walls together may take ``min(stiffness_bound(α_lo + α_w), stiffness_bound(α_cap)) / g``
   less what the spring and the joint-limit field take, α_w their own damping (which grows
   with √k, so the bisection credits it), and never less than ``WALL_MIN_SHARE`` of the
   joint's stiffness budget (a wall always pushes). Beyond that slope the push continues
   linearly from its knee (:func:`.wall_stiffness_cap.knee_push_scale`), still growing towards
   the wall; the wall's damping follows the capped slope. With one tick of delay this binds
   only millimetres from a wall (Table I's walls: from ~5 mm); with three, from ~8 mm.
"""
from __future__ import annotations

import math
from collections import namedtuple
from functools import lru_cache

import numpy as np

from .jit import inlined_kernel, kernel
from ..model.small_linalg import cholesky_lower, inverse_quadratic_form

MAX_DELAY_TICKS = 3
B_INIT_SHARE = 0.5  # at most this share of a joint's damping budget goes to B_init
SPRING_SHARE = 0.5  # at most this share of a joint's stiffness budget goes to the spatial spring
WALL_MIN_SHARE = 0.25  # the walls keep at least this share of a joint's stiffness budget
STIFFNESS_TABLE_POINTS = 65  # samples of stiffness_bound over α ∈ [0, velocity_feedback_bound(d)]


def velocity_feedback_bound(delay_ticks: int) -> float:
    """The largest stable normalised velocity gain α = b Δt / m for a delay of d ticks."""
    return 2.0 * math.sin(math.pi / (2.0 * (2 * int(delay_ticks) + 1)))


def characteristic_roots(alpha: float, kappa: float, delay_ticks: int) -> np.ndarray:
    """Roots of z^d (z − 1)² + α (z − 1) + κ z (the free position z = 1 removed when κ = 0)."""
    d = int(delay_ticks)
    coefficients = np.zeros(d + 3)
    coefficients[:3] = (1.0, -2.0, 1.0)
    coefficients[-2] += alpha + kappa
    coefficients[-1] -= alpha
    roots = np.roots(coefficients)
    if kappa == 0.0:
        roots = np.delete(roots, np.argmin(np.abs(roots - 1.0)))
    return roots


def spectral_radius(alpha: float, kappa: float, delay_ticks: int) -> float:
    """max |z| over the loop's roots (< 1: stable)."""
    return float(np.max(np.abs(characteristic_roots(alpha, kappa, delay_ticks))))


def stiffness_bound(alpha: float, delay_ticks: int) -> float:
    """The largest stable normalised stiffness κ = k Δt² / m at damping α (0 where α
    itself is not stable)."""
    d = int(delay_ticks)
    if d == 0:
        return max(0.0, 4.0 - 2.0 * alpha) if 0.0 <= alpha < 2.0 else 0.0
    if d == 1:
        return max(0.0, alpha * (1.0 - alpha))
    if not 0.0 < alpha < velocity_feedback_bound(d):
        return 0.0
    low, high = 0.0, 4.0
    for _ in range(60):
        middle = 0.5 * (low + high)
        if spectral_radius(alpha, middle, d) < 1.0:
            low = middle
        else:
            high = middle
    return low


@lru_cache(maxsize=None)
def stiffness_bound_table(delay_ticks: int) -> np.ndarray:
    """:func:`stiffness_bound` at ``STIFFNESS_TABLE_POINTS`` evenly spaced α from 0 to
    :func:`velocity_feedback_bound` (read by the tick kernel, :func:`interpolated_bound`)."""
    bound = velocity_feedback_bound(delay_ticks)
    table = np.array([stiffness_bound(alpha, delay_ticks)
                      for alpha in np.linspace(0.0, bound, STIFFNESS_TABLE_POINTS)])
    table.setflags(write=False)
    return table


@kernel
def interpolated_bound(alpha, table, alpha_bound):
    """:func:`stiffness_bound` at ``alpha`` from its table (linear between the samples;
    0 outside [0, alpha_bound])."""
    if not 0.0 <= alpha < alpha_bound:
        return 0.0
    position = alpha / alpha_bound * (table.shape[0] - 1)
    index = min(int(position), table.shape[0] - 2)
    fraction = position - index
    return table[index] + fraction * (table[index + 1] - table[index])


@kernel
def capped_joint_limit_stiffness(stiffness, inertia, mass_diagonal, damping_ratio, alpha_other, alpha_cap, table,
                                 alpha_bound, gain_margin, period_s, kappa_taken):
    """The joint-limit field's stiffness after cap 2 of the module docstring (N m/rad).

    ``stiffness`` is the field's own slope at the joint's distance, ``inertia`` m,
    ``mass_diagonal`` M_ii (the field damping is 2 ζ √(k M_ii)), ``alpha_other`` the
    joint's damping before the field's (normalised), ``alpha_cap`` the damping budget,
    ``kappa_taken`` the stiffness budget (normalised) already given to the spring. The
    field's own damping counts towards α_lo, up to the budget."""
    scale = period_s * period_s / inertia
    at_budget = interpolated_bound(alpha_cap, table, alpha_bound)

    def allowed(kappa):
        alpha_field = 2.0 * damping_ratio * np.sqrt(kappa * mass_diagonal / inertia)
        alpha_low = alpha_other + min(alpha_field, max(alpha_cap - alpha_other, 0.0))
        return min(interpolated_bound(alpha_low, table, alpha_bound), at_budget) / gain_margin - kappa_taken

    kappa = stiffness * scale
    if kappa <= allowed(kappa):
        return stiffness
    low, high = 0.0, kappa
    for _ in range(40):
        middle = 0.5 * (low + high)
        if middle <= allowed(middle):
            low = middle
        else:
            high = middle
    return low / scale


JointBudget = namedtuple("JointBudget", (
    "capped",                  # the caps apply: on, and M positive definite
    "positive_definite",       # M's Cholesky factor exists
    "mass_factor",             # L with L Lᵀ = M
    "mass_diagonal",           # M_ii
    "inertia",                 # m_i = 1 / (M⁻¹)_ii (M_ii when not capped)
    "period_s",                # Δt the caps assume
    "alpha_cap",               # the normalised damping budget, velocity_feedback_bound / g
    "bound_table",             # stiffness_bound over α for the loop's delay (stiffness_bound_table)
    "damping_budget",          # α_cap m_i / Δt per joint, N m s/rad (inf when not capped)
    "remaining",               # what the terms so far left of it; each field takes its part
    "initial_damping_shrink",  # D_ii^½ of B_eff = D^½ B_init D^½
    "stiffness_budget",        # per joint, normalised, at the damping of B_eff
    "spring_kappa",            # the spring's normalised joint stiffness, after cap 3
    "joint_limit_kappa",       # the joint-limit field's, after cap 2
))
JointBudget.__doc__ = """What one tick's stability caps allow each joint (caps 1-3, 6 of the module
docstring), and what the terms of eq. (2) have taken of it so far."""


@inlined_kernel
def joint_budget(mass, initial_damping, settings, bound_table):
    """Cap 1 for one tick: each joint's velocity-feedback budget α_cap m_i / Δt (m_i =
    1 / (M⁻¹)_ii, the lightest inertia the joint shows), B_init within ``B_INIT_SHARE``
    of it (B_eff = D^½ B D^½, D_ii = min(1, share_i / B_ii)), and the stiffness budget at
    the damping B_eff leaves. ``settings`` is a :class:`.tick_inputs.TickSettings`,
    ``bound_table`` the :func:`stiffness_bound_table` of the loop's delay."""
    n = mass.shape[0]
    mass_diagonal = np.empty(n)
    damping_diagonal = np.empty(n)
    for i in range(n):
        mass_diagonal[i] = mass[i, i]
        damping_diagonal[i] = max(initial_damping[i, i], 1e-12)
    mass_factor, positive_definite = cholesky_lower(mass)
    capped = positive_definite and settings.stability_caps != 0.0
    period = settings.loop_period_s  # the configured period: one long gap is no loop period
    alpha_bound = settings.velocity_feedback_bound
    alpha_cap = alpha_bound / settings.stability_gain_margin
    inertia = np.empty(n)
    budget = np.full(n, np.inf)
    unit = np.zeros(n)
    for i in range(n):
        if capped:
            unit[i] = 1.0
            inertia[i] = 1.0 / inverse_quadratic_form(mass_factor, unit)
            unit[i] = 0.0
            budget[i] = alpha_cap * inertia[i] / period
        else:
            inertia[i] = mass_diagonal[i]
    shrink = np.empty(n)
    remaining = np.empty(n)
    for i in range(n):
        shrink[i] = np.sqrt(min(1.0, B_INIT_SHARE * budget[i] / damping_diagonal[i]))
        remaining[i] = max(budget[i] - shrink[i] * shrink[i] * initial_damping[i, i], 0.0)
    stiffness_budget = np.full(n, np.inf)
    if capped:
        at_budget = interpolated_bound(alpha_cap, bound_table, alpha_bound)
        for i in range(n):
            alpha_b = (budget[i] - remaining[i]) * period / inertia[i]
            stiffness_budget[i] = min(interpolated_bound(alpha_b, bound_table, alpha_bound), at_budget) \
                / settings.stability_gain_margin
    return JointBudget(capped, positive_definite, mass_factor, mass_diagonal, inertia, period, alpha_cap, bound_table,
                       budget, remaining, shrink, stiffness_budget, np.zeros(n), np.zeros(n))
