"""The repulsive potential σ(d) of a virtual wall (paper eq. 19) and the slope of its push."""
from __future__ import annotations

from .jit import kernel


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
