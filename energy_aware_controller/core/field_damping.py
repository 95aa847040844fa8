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
  accepts; ``d_i`` is capped at ``M_ii / Δt`` when the loop period is known.

All only dissipate (``τᵀ q̇ ≤ 0``), so they never add energy.
"""
from __future__ import annotations

import numpy as np


def joint_limit_damping_torque_nm(stiffness_nm_per_rad: np.ndarray, mass_diagonal: np.ndarray,
                                  dq_rad_per_s: np.ndarray, damping_ratio: float) -> np.ndarray:
    """τ of the joint-limit field damping (zero where the stiffness is zero)."""
    return -2.0 * damping_ratio * np.sqrt(stiffness_nm_per_rad * mass_diagonal) * dq_rad_per_s


def wall_damping_torque_nm(jacobian_linear_world: np.ndarray, normal_world: np.ndarray,
                           stiffness_n_per_m: float, inverse_mass: np.ndarray, dq_rad_per_s: np.ndarray,
                           damping_ratio: float) -> np.ndarray:
    """τ of one wall field's damping at one point (see the module docstring)."""
    row = normal_world @ jacobian_linear_world            # nᵀ J_v
    mobility = float(row @ inverse_mass @ row)            # 1 / effective mass
    if mobility <= 1e-12:
        return np.zeros(dq_rad_per_s.shape[0])
    damping = 2.0 * damping_ratio * np.sqrt(stiffness_n_per_m / mobility)
    return -damping * float(row @ dq_rad_per_s) * row


def velocity_limit_damping_torque_nm(dq_rad_per_s: np.ndarray, soft_limit_rad_per_s: np.ndarray,
                                     gain_nms_per_rad: np.ndarray) -> np.ndarray | None:
    """τ of the soft velocity limit (None when every joint is below its soft limit)."""
    excess = dq_rad_per_s - np.clip(dq_rad_per_s, -soft_limit_rad_per_s, soft_limit_rad_per_s)
    if not excess.any():
        return None
    return -gain_nms_per_rad * excess
