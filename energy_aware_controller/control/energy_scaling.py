"""Energy scaling of the spatial spring (paper eqs. 10, 12).

``T = ½ q̇ᵀ M(q) q̇`` and the unscaled spring energy U give ``E_total = T + U``.
When ``E_total > E_max`` the co-stiffnesses are scaled by
``λ = (E_max − T) / U`` clamped to [0, 1] (T alone can exceed E_max while someone
shoves the arm: then λ = 0), so that the stored energy ``T + λ U ≤ E_max``.
"""
from __future__ import annotations

import numpy as np

from .jit import inlined_kernel, kernel


def kinetic_energy_j(mass_matrix: np.ndarray, dq_rad_per_s: np.ndarray) -> float:
    """T = ½ q̇ᵀ M(q) q̇."""
    return 0.5 * float(dq_rad_per_s @ mass_matrix @ dq_rad_per_s)


@kernel
def energy_scaling_factor(kinetic_j, spring_j, energy_limit_j):
    """λ of eq. (10) for E_max = ``energy_limit_j``, clamped to [0, 1]."""
    if kinetic_j + spring_j <= energy_limit_j:
        return 1.0
    if spring_j <= 0.0:  # only when U == 0 and T > E_max: nothing to scale
        return 1.0
    return min(1.0, max(0.0, (energy_limit_j - kinetic_j) / spring_j))


@inlined_kernel
def kinetic_energy(mass, dq_rad_per_s):
    """T = ½ q̇ᵀ M(q) q̇ inside the kernels."""
    n = dq_rad_per_s.shape[0]
    kinetic = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += mass[i, j] * dq_rad_per_s[j]
        kinetic += 0.5 * dq_rad_per_s[i] * row
    return kinetic


@inlined_kernel
def rise_limited_energy_scaling(kinetic_j, spring_j, settings, last_scales):
    """λ of eq. (10) for E_max = ``settings.energy_limit_j`` (a
    :class:`.tick_inputs.TickSettings`): it falls at once and rises at most
    ``settings.scale_rise_per_tick`` above the last tick's λ (``last_scales[0]``; cap 4
    of :mod:`.loop_stability`)."""
    lam = energy_scaling_factor(kinetic_j, spring_j, settings.energy_limit_j)
    if last_scales.shape[0] >= 2 and settings.scale_rise_per_tick > 0.0:
        lam = min(lam, last_scales[0] + settings.scale_rise_per_tick)
    return lam
