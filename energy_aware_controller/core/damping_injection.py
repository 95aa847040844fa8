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

from .jit import kernel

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
