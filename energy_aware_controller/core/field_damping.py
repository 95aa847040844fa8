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

from .jit import kernel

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


def wall_damping_torque_nm(jacobian_linear_world: np.ndarray, normal_world: np.ndarray,
                           stiffness_n_per_m: float, inverse_mass: np.ndarray, dq_rad_per_s: np.ndarray,
                           damping_ratio: float) -> np.ndarray:
    """τ of one wall field's damping at one point (see the module docstring)."""
    row = np.asarray(normal_world, dtype=float) @ jacobian_linear_world     # nᵀ J_v
    torque = np.zeros(len(dq_rad_per_s))
    add_wall_damping(row, float(row @ inverse_mass @ row), float(stiffness_n_per_m),
                     np.asarray(dq_rad_per_s, dtype=float), float(damping_ratio), torque)
    return torque
