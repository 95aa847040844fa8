"""Joint limit avoidance by repulsive joint torques (paper eqs. 23–24).

Per joint, with ``q̲ = q − q_min`` and ``q̄ = q_max − q`` (24), activation distances
``q̲_J, q̄_J`` and gain Ω (23)::

    τ_JLA = +Ω/q̲² (1/q̲ − 1/q̲_J)   if q̲ ≤ q̲_J
            −Ω/q̄² (1/q̄ − 1/q̄_J)   if q̄ ≤ q̄_J
            0                       otherwise

At or past a limit the distance is clamped to ``saturation_distance_rad`` so the
torque keeps its saturated value and keeps pointing back (never flips, never ∞).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .jit import inlined_kernel, kernel
from .loop_stability import SPRING_SHARE, capped_joint_limit_stiffness


@kernel
def _field_side(distance, activation, gain_omega, stiffness_cap):
    """(|τ|, |dτ/dq|) of one side of eq. (23) at a (clamped) distance inside the zone.

    Where the field's slope Ω (3/δ⁴ − 2/(q_J δ³)) exceeds ``stiffness_cap`` (the loop's
    stability cap, :mod:`.loop_stability`; inf = none), the torque continues linearly
    with the capped slope from the distance δ* at which the slope reaches the cap (the
    slope falls monotonically with δ inside the zone)."""
    stiffness = gain_omega * (3.0 / distance ** 4 - 2.0 / (activation * distance ** 3))
    if stiffness <= stiffness_cap:
        return gain_omega / (distance * distance) * (1.0 / distance - 1.0 / activation), stiffness
    low, high = distance, activation
    for _ in range(50):
        middle = 0.5 * (low + high)
        if gain_omega * (3.0 / middle ** 4 - 2.0 / (activation * middle ** 3)) > stiffness_cap:
            low = middle
        else:
            high = middle
    knee = high
    torque = gain_omega / (knee * knee) * (1.0 / knee - 1.0 / activation) + stiffness_cap * (knee - distance)
    return torque, stiffness_cap


@kernel
def capped_joint_limit_torque_and_stiffness(q_rad, table, gain_omega, saturation_distance_rad, stiffness_cap,
                                            torque_out, stiffness_out):
    """τ_JLA of eq. (23) and |dτ_JLA/dq| per joint, *added* to ``torque_out`` and
    ``stiffness_out``; ``table`` rows are lower limit, upper limit and activation
    distance; ``stiffness_cap`` per joint (inf: the paper's field). Distances are clamped
    to the saturation distance (at or past a limit the torque keeps its saturated value).
    Returns True when a joint is in a zone."""
    active = False
    for i in range(q_rad.shape[0]):
        activation = table[2, i]
        below = max(q_rad[i] - table[0, i], saturation_distance_rad)
        above = max(table[1, i] - q_rad[i], saturation_distance_rad)
        if below <= activation:
            torque, stiffness = _field_side(below, activation, gain_omega, stiffness_cap[i])
            torque_out[i] += torque
            stiffness_out[i] += stiffness
            active = True
        if above <= activation:
            torque, stiffness = _field_side(above, activation, gain_omega, stiffness_cap[i])
            torque_out[i] -= torque
            stiffness_out[i] += stiffness
            active = True
    return active


@kernel
def joint_limit_torque_and_stiffness(q_rad, table, gain_omega, saturation_distance_rad, torque_out, stiffness_out):
    """τ_JLA of eq. (23) and |dτ_JLA/dq| = Ω (3/q̲⁴ − 2/(q̲_J q̲³)) per joint, *added* to
    ``torque_out`` and ``stiffness_out`` (the paper's field, no stiffness cap; see
    :func:`capped_joint_limit_torque_and_stiffness`). Returns True when a joint is in a zone.
    """
    return capped_joint_limit_torque_and_stiffness(q_rad, table, gain_omega, saturation_distance_rad,
                                                   np.full(q_rad.shape[0], np.inf), torque_out, stiffness_out)


@inlined_kernel
def add_joint_limit_torque(q_rad, table, settings, budget, torque_out):
    """τ_JLA of eqs. (23)–(24) *added* to ``torque_out``, its stiffness within cap 2 of
    :mod:`.loop_stability` (``budget`` a :class:`.loop_stability.JointBudget`, whose
    ``joint_limit_kappa`` it fills): where the paper's field is stiffer than a joint allows,
    the field continues linearly beyond its knee. ``table`` as
    :func:`capped_joint_limit_torque_and_stiffness`; ``settings`` a
    :class:`.tick_inputs.TickSettings`. Returns |dτ_JLA/dq| per joint (zero outside the
    zones and when the field is off), for its damping (:mod:`.field_damping`)."""
    n = q_rad.shape[0]
    stiffness = np.zeros(n)
    if not settings.joint_limits_enabled:
        return stiffness
    gain, saturation = settings.joint_limit_gain, settings.joint_limit_saturation_rad
    if not joint_limit_torque_and_stiffness(q_rad, table, gain, saturation, torque_out, stiffness):
        return stiffness
    if not budget.capped:
        return stiffness
    period, inertia = budget.period_s, budget.inertia
    stiffness_cap = np.full(n, np.inf)
    capped_any = False
    for i in range(n):
        if stiffness[i] > 0.0:
            alpha_b = (budget.damping_budget[i] - budget.remaining[i]) * period / inertia[i]
            stiffness_cap[i] = capped_joint_limit_stiffness(
                stiffness[i], inertia[i], budget.mass_diagonal[i], settings.joint_limit_damping_ratio, alpha_b,
                budget.alpha_cap, budget.bound_table, settings.velocity_feedback_bound,
                settings.stability_gain_margin, period, SPRING_SHARE * budget.stiffness_budget[i])
            capped_any = capped_any or stiffness_cap[i] < stiffness[i]
    if capped_any:
        torque_out[:] = 0.0
        stiffness[:] = 0.0
        capped_joint_limit_torque_and_stiffness(q_rad, table, gain, saturation, stiffness_cap, torque_out, stiffness)
    for i in range(n):
        budget.joint_limit_kappa[i] = stiffness[i] * period * period / inertia[i]
    return stiffness


@dataclass(frozen=True)
class JointLimitField:
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    activation_distance_rad: np.ndarray
    gain_omega: float
    saturation_distance_rad: float = 0.02
    table: np.ndarray = field(init=False, repr=False, default=None)  # rows: lower, upper, activation

    def __post_init__(self) -> None:
        lower = np.asarray(self.lower_rad, dtype=float)
        upper = np.asarray(self.upper_rad, dtype=float)
        activation = np.asarray(self.activation_distance_rad, dtype=float)
        if activation.ndim == 0:
            activation = np.full(lower.shape, float(activation))
        if lower.ndim != 1 or upper.shape != lower.shape or activation.shape != lower.shape:
            raise ConfigError(f"joint limits need equal lengths: lower {lower.shape}, upper {upper.shape}, "
                              f"activation distance {activation.shape}")
        for name, values in (("lower limit", lower), ("upper limit", upper), ("activation distance", activation)):
            if not np.all(np.isfinite(values)):
                raise ConfigError(f"joint {name} must be finite, got {values.tolist()}")
        if np.any(upper <= lower):
            bad = int(np.argmax(upper <= lower))
            raise ConfigError(f"joint {bad + 1}: upper limit {upper[bad]} must exceed lower limit {lower[bad]}")
        if np.any(activation <= 0.0):
            raise ConfigError(f"joint limit activation distances must be > 0 rad, got {activation.tolist()}")
        if np.any(2.0 * activation > upper - lower):
            bad = int(np.argmax(2.0 * activation > upper - lower))
            raise ConfigError(f"joint {bad + 1}: activation distance {activation[bad]} rad overlaps from both "
                              f"limits (range {upper[bad] - lower[bad]:.4g} rad)")
        if not (np.isfinite(self.gain_omega) and self.gain_omega >= 0.0):
            raise ConfigError(f"joint limit gain Omega must be finite and >= 0, got {self.gain_omega!r}")
        if not (np.isfinite(self.saturation_distance_rad)
                and 0.0 < self.saturation_distance_rad < float(activation.min())):
            raise ConfigError(f"joint limit saturation distance must be in (0, {float(activation.min())}) rad, "
                              f"got {self.saturation_distance_rad!r}")
        object.__setattr__(self, "lower_rad", lower)
        object.__setattr__(self, "upper_rad", upper)
        object.__setattr__(self, "activation_distance_rad", activation)
        table = np.ascontiguousarray(np.stack((lower, upper, activation)))
        table.setflags(write=False)
        object.__setattr__(self, "table", table)

    def torque_nm(self, q_rad: np.ndarray) -> np.ndarray:
        """τ_JLA (eq. 23) for every joint."""
        torque, stiffness = np.zeros(q_rad.shape[0]), np.zeros(q_rad.shape[0])
        joint_limit_torque_and_stiffness(np.asarray(q_rad, dtype=float), self.table, self.gain_omega,
                                         self.saturation_distance_rad, torque, stiffness)
        return torque

    def stiffness_nm_per_rad(self, q_rad: np.ndarray) -> np.ndarray:
        """|dτ_JLA/dq| per joint (for the field damping, :mod:`.field_damping`)."""
        torque, stiffness = np.zeros(q_rad.shape[0]), np.zeros(q_rad.shape[0])
        joint_limit_torque_and_stiffness(np.asarray(q_rad, dtype=float), self.table, self.gain_omega,
                                         self.saturation_distance_rad, torque, stiffness)
        return stiffness
