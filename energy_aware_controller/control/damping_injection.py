"""Damping injection that caps the power of the motion (paper eqs. 13–15).

``P = (τ_Motion − B q̇)ᵀ q̇`` with the (λ-scaled) motion torque and the initial
damping B. If ``P > P_max`` the damping is scaled by
``β = (τ_Motionᵀ q̇ − P_max) / (q̇ᵀ B q̇)`` (≥ 1 there), else β = 1, and
``τ_Damping = β B q̇`` — so the resulting power equals P_max.

Digital stability (an addition to the paper): a controller sampling every Δt whose
command acts d ticks late rings, and beyond a bound diverges, when its velocity feedback
is too strong for the inertia it acts on (:mod:`.loop_stability`). The tick kernel
gives β the part of each joint's damping budget that B_init and the field damping
leave (``beta_cap`` ≥ 1); when eq. (15) asks for more, β is held at the cap and the
motion torque is scaled down instead, by the factor that keeps the power at P_max
(``s τ_Mᵀq̇ − β q̇ᵀBq̇ = P_max``); such ticks are reported. The tick kernel then lets β
and s move towards these values by at most ``power_cap_rate_per_s`` · Δt per tick
(:mod:`.loop_stability`, cap 5).
"""
from __future__ import annotations

import numpy as np

from .jit import inlined_kernel, kernel

# Below this q̇ᵀBq̇ (W) the motion has no power to cap: keeps β finite as q̇ → 0.
_MIN_DAMPING_POWER_W = 1e-12


def motion_power_w(motion_torque_nm: np.ndarray, damping_nms_per_rad: np.ndarray,
                   dq_rad_per_s: np.ndarray) -> float:
    """P_motion of eq. (13)."""
    return float((motion_torque_nm - damping_nms_per_rad @ dq_rad_per_s) @ dq_rad_per_s)


def damping_scaling_factor(motion_torque_nm: np.ndarray, damping_nms_per_rad: np.ndarray,
                           dq_rad_per_s: np.ndarray, max_power_w: float) -> float:
    """β of eq. (15); 1 when the power is within P_max or q̇ is (numerically) zero."""
    return damping_scaling_factor_from_powers(float(motion_torque_nm @ dq_rad_per_s),
                                              float(dq_rad_per_s @ damping_nms_per_rad @ dq_rad_per_s),
                                              max_power_w)


@kernel
def damping_scaling_factor_from_powers(spring_power_w, damping_power_w, max_power_w):
    """β of eq. (15) from τ_Motionᵀ q̇ and q̇ᵀ B q̇ (W)."""
    if damping_power_w < _MIN_DAMPING_POWER_W or spring_power_w - damping_power_w <= max_power_w:
        return 1.0
    return max(1.0, (spring_power_w - max_power_w) / damping_power_w)


@kernel
def inject_damping(spring_power_w, damping_power_w, max_power_w, beta_cap):
    """(β, capped, motion scale) of eqs. (13)–(15) with the stability cap.

    With ``beta_cap`` = inf this is eq. (15) alone (scale 1). Otherwise β is held at
    ``max(1, beta_cap)`` and the motion torque scaled by
    ``s = clip((P_max + β q̇ᵀBq̇) / τ_Mᵀq̇, 0, 1)`` so the power still equals P_max.
    """
    beta = damping_scaling_factor_from_powers(spring_power_w, damping_power_w, max_power_w)
    stable = max(1.0, beta_cap)
    if beta > stable:
        return stable, True, min(1.0, max(0.0, (max_power_w + stable * damping_power_w) / spring_power_w))
    return beta, False, 1.0


@inlined_kernel
def damped_velocity(initial_damping, shrink, dq_rad_per_s):
    """B_eff q̇ with B_eff = D^½ B_init D^½ (``shrink`` = D^½ from the joint budget,
    :func:`.loop_stability.joint_budget`): the damping torque of eq. (14) at β = 1."""
    n = dq_rad_per_s.shape[0]
    damping_dq = np.zeros(n)
    for i in range(n):
        for j in range(n):
            damping_dq[i] += shrink[i] * shrink[j] * initial_damping[i, j] * dq_rad_per_s[j]
    return damping_dq


@inlined_kernel
def beta_stability_cap(initial_damping, budget, field_gain_taken):
    """The largest β each joint's stability budget allows (inf when the caps are off):
    B_eff's own share plus what the field dampings left (``budget.remaining`` less the
    walls' and velocity limits' ``field_gain_taken``), over B_eff's share."""
    beta_cap = np.inf
    if not budget.capped:
        return beta_cap
    shrink, remaining = budget.initial_damping_shrink, budget.remaining
    for i in range(field_gain_taken.shape[0]):
        applied = shrink[i] * shrink[i] * initial_damping[i, i]
        beta_cap = min(beta_cap, (applied + remaining[i] - field_gain_taken[i]) / applied)
    return beta_cap


@inlined_kernel
def add_damping_injection(motion_nm, damping_dq, dq_rad_per_s, settings, beta_cap, last_scales, damping_out):
    """τ_Damping = β B_eff q̇ of eqs. (13)–(15) into ``damping_out``, β within
    ``beta_cap`` (:func:`inject_damping`, P_max = ``settings.power_limit_w``), and the
    motion torque scaled in place. With ``settings.power_cap_rate_per_tick`` > 0, β and the
    motion scale move towards eq. (15)'s values by at most that per tick, both ways, from
    the last tick's (``last_scales[2]``, ``last_scales[1]``; cap 5 of :mod:`.loop_stability`);
    otherwise the motion scale rises at most ``settings.scale_rise_per_tick`` (cap 4).
    ``settings`` is a :class:`.tick_inputs.TickSettings`. Returns (β, whether the cap held
    β, the motion scale, P_motion of eq. 13)."""
    n = dq_rad_per_s.shape[0]
    spring_power = 0.0
    damping_power = 0.0
    for i in range(n):
        spring_power += motion_nm[i] * dq_rad_per_s[i]
        damping_power += damping_dq[i] * dq_rad_per_s[i]
    beta, capped, motion_scale = inject_damping(spring_power, damping_power, settings.power_limit_w, beta_cap)
    rate = settings.power_cap_rate_per_tick
    if last_scales.shape[0] >= 3 and rate > 0.0:
        # β stays within its stability cap
        beta = min(max(beta, last_scales[2] - rate), last_scales[2] + rate, max(1.0, beta_cap))
        beta = max(beta, 1.0)
        motion_scale = min(max(motion_scale, last_scales[1] - rate), last_scales[1] + rate, 1.0)
        motion_scale = max(motion_scale, 0.0)
    elif last_scales.shape[0] >= 2 and settings.scale_rise_per_tick > 0.0:
        motion_scale = min(motion_scale, last_scales[1] + settings.scale_rise_per_tick)
    for i in range(n):
        motion_nm[i] *= motion_scale
        damping_out[i] = beta * damping_dq[i]
    return beta, capped, motion_scale, spring_power - damping_power
