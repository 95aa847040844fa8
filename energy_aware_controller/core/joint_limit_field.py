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

from .errors import ConfigError


@dataclass(frozen=True)
class JointLimitField:
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    activation_distance_rad: np.ndarray
    gain_omega: float
    saturation_distance_rad: float = 0.02
    _inactive_band: tuple = field(init=False, repr=False, default=())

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
        object.__setattr__(self, "_inactive_band", ((lower + activation).tolist(), (upper - activation).tolist()))

    def torque_nm(self, q_rad: np.ndarray) -> np.ndarray:
        """τ_JLA (eq. 23) for every joint."""
        torque = self.active_torque_nm(q_rad)
        return np.zeros(q_rad.shape[0]) if torque is None else torque

    def active_torque_nm(self, q_rad: np.ndarray) -> np.ndarray | None:
        """τ_JLA, or None when every joint is outside its activation zone (the common case,
        checked on Python floats: cheaper than the array expression)."""
        lower_edge, upper_edge = self._inactive_band
        if all(lo < qi < hi for qi, lo, hi in zip(q_rad.tolist(), lower_edge, upper_edge)):
            return None
        dist_lower = np.maximum(q_rad - self.lower_rad, self.saturation_distance_rad)
        dist_upper = np.maximum(self.upper_rad - q_rad, self.saturation_distance_rad)
        act = self.activation_distance_rad
        push_up = np.where(dist_lower <= act,
                           self.gain_omega / dist_lower**2 * (1.0 / dist_lower - 1.0 / act), 0.0)
        push_down = np.where(dist_upper <= act,
                             self.gain_omega / dist_upper**2 * (1.0 / dist_upper - 1.0 / act), 0.0)
        return push_up - push_down

    def stiffness_nm_per_rad(self, q_rad: np.ndarray) -> np.ndarray:
        """|dτ_JLA/dq| per joint: Ω (3/q̲⁴ − 2/(q̲_J q̲³)) inside a zone (at the saturation
        distance closer in), 0 outside (for the field damping, :mod:`.field_damping`)."""
        act = self.activation_distance_rad
        stiffness = np.zeros(q_rad.shape[0])
        for distance in (np.maximum(q_rad - self.lower_rad, self.saturation_distance_rad),
                         np.maximum(self.upper_rad - q_rad, self.saturation_distance_rad)):
            inside = distance <= act
            stiffness += np.where(inside, self.gain_omega * (3.0 / distance**4 - 2.0 / (act * distance**3)), 0.0)
        return stiffness

    def distance_to_limits_rad(self, q_rad: np.ndarray) -> np.ndarray:
        """min(q̲, q̄) per joint (negative when past a limit)."""
        return np.minimum(q_rad - self.lower_rad, self.upper_rad - q_rad)
