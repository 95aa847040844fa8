"""The check every joint torque passes before it goes on the wire.

In the spirit of a command guard between controller and robot: a command from
the controller is

1. **rejected** (``InputError``, the previous output is kept by the caller) when it
   does not hold exactly one value per joint or any value is not finite;
2. **clipped** to ``±limit_nm`` per joint (the data-sheet torque limits) and
   flagged;
3. **rate-limited**: the torque actually sent moves towards the clipped target by
   at most ``max_rate_nm_per_s · dt`` per joint and cycle, so a step in the command
   (start-up, a command time-out falling back to zero, a controller restart)
   reaches the robot as a ramp.

Counters (``rejected``, ``clipped``, ``rate_limited``) feed the diagnostics. The
output is always finite: NaN can never be sent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError, InputError


@dataclass(frozen=True)
class TorqueGuardConfig:
    """``limit_nm``: per-joint |τ| bound (N m); ``max_rate_nm_per_s``: per-joint slew bound."""

    limit_nm: tuple[float, ...]
    max_rate_nm_per_s: float = 5000.0

    def __post_init__(self) -> None:
        limits = np.asarray(self.limit_nm, dtype=float)
        if limits.ndim != 1 or limits.size == 0 or not np.all(np.isfinite(limits)) or np.any(limits <= 0):
            raise ConfigError(f"torque limits must be finite and > 0, got {self.limit_nm!r}")
        if not (np.isfinite(self.max_rate_nm_per_s) and self.max_rate_nm_per_s > 0):
            raise ConfigError(f"max_rate_nm_per_s must be finite and > 0, got {self.max_rate_nm_per_s!r}")


@dataclass
class TorqueGuardCounters:
    accepted: int = 0  # commands that passed validate()
    rejected: int = 0
    clipped: int = 0
    rate_limited: int = 0
    last_rejection: str = ""


class TorqueGuard:
    """Validate, clip and rate-limit joint torques (see module docstring)."""

    def __init__(self, config: TorqueGuardConfig):
        self.config = config
        self._limit = np.asarray(config.limit_nm, dtype=float)
        self._zeros = np.zeros_like(self._limit)
        self._output = self._zeros.tolist()  # what was sent last (N m)
        self._target = self._zeros.copy()  # what the last step aimed at
        self._bounds: tuple[float, np.ndarray, np.ndarray] | None = None  # (dt, low, high) of the next step
        self.counters = TorqueGuardCounters()

    @property
    def size(self) -> int:
        return self._limit.size

    @property
    def output_nm(self) -> np.ndarray:
        return np.array(self._output, dtype=float)

    def validate(self, torque_nm) -> np.ndarray:
        """The command clipped to the limits.

        Raises:
            InputError: wrong length or a non-finite value (counted as rejected; a
            command that passes is counted as accepted).
        """
        try:
            torque = np.asarray(torque_nm, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            self._reject(f"torque command is not numeric: {torque_nm!r}")
        if torque.size != self.size:
            self._reject(f"torque command has {torque.size} values, expected {self.size}")
        bad = np.flatnonzero(~np.isfinite(torque))
        if bad.size:
            self._reject(f"torque command value {torque[bad[0]]!r} at index {int(bad[0])} is not finite")
        clipped = np.clip(torque, -self._limit, self._limit)
        if np.any(clipped != torque):
            self.counters.clipped += 1
        self.counters.accepted += 1
        return clipped

    def step(self, target_nm, dt_s: float) -> list[float]:
        """Move the output towards ``target_nm`` (already validated) by at most rate·dt.

        Returns the new output as a list of floats (N m). The output moves to
        ``target`` clipped to ``[max(−limit, previous − rate·dt), min(limit, previous
        + rate·dt)]``: the same as clipping to the limits and then limiting the
        step. This runs in the FRI reply path every cycle, so the interval comes
        from :meth:`prepare` (called after the previous reply) when it was called
        with the same ``dt_s``, and the rate-limit counter is updated there too.
        """
        bounds = self._bounds
        if bounds is None or bounds[0] != dt_s:
            self.prepare(dt_s)
            bounds = self._bounds
        target = np.asarray(target_nm, dtype=float)
        if target.shape != self._limit.shape or not math.isfinite(sum(target.tolist())):
            target = self._zeros  # unreachable through validate() and a finite q; never send NaN
        output = np.minimum(np.maximum(target, bounds[1]), bounds[2]).tolist()
        self._output, self._target, self._bounds = output, target, None
        return output

    def prepare(self, dt_s: float) -> None:
        """Off the reply path: count the last step if it was rate-limited, and compute
        the interval of the next step for a cycle of ``dt_s``."""
        output = np.asarray(self._output, dtype=float)
        limit = self._limit
        if self._bounds is None and (output != np.minimum(np.maximum(self._target, -limit), limit)).any():
            self.counters.rate_limited += 1
        max_step = self.config.max_rate_nm_per_s * max(float(dt_s), 0.0)
        self._bounds = (dt_s, np.maximum(output - max_step, -limit), np.minimum(output + max_step, limit))

    def reset(self) -> None:
        """Output back to zero at once (the session left COMMANDING_ACTIVE)."""
        self._output = self._zeros.tolist()
        self._target = self._zeros.copy()
        self._bounds = None

    def _reject(self, reason: str):
        self.counters.rejected += 1
        self.counters.last_rejection = reason
        raise InputError(reason)
