"""The torque shapings the Monte Carlo compares: the rate limit on the whole sum, and the variants
``--compare-rate-limit`` runs besides the configured shaping."""
from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ...control.saturation import saturate_torque_nm

if TYPE_CHECKING:
    from .run_settings import RunSettings


class WholeSumRateLimit:
    """The rate limit on the whole sum (``shaping: whole_sum``), to compare with the core's
    shaping, which exempts the constraint fields: each joint's whole command changes by at
    most ``max_change_nm`` per tick (not the first tick after an activation), then is
    saturated to ``torque_limits_nm``. The core's own rate limit is off in this mode."""

    def __init__(self, max_change_nm: float, torque_limits_nm: np.ndarray):
        self.max_change_nm = max_change_nm
        self.torque_limits_nm = torque_limits_nm
        self.last_nm: np.ndarray | None = None

    def __call__(self, step) -> tuple[np.ndarray, bool | None]:
        """(torque to send, whether the limit held a joint back; None when it did not apply)."""
        command = step.tick.torque_unsaturated_nm
        limited = None
        if self.last_nm is not None and not step.activated:
            change = command - self.last_nm
            limited = bool(np.any(np.abs(change) > self.max_change_nm))
            command = self.last_nm + np.clip(change, -self.max_change_nm, self.max_change_nm)
        torque, _ = saturate_torque_nm(command, self.torque_limits_nm)
        self.last_nm = torque
        return torque, limited


VARIANTS = {
    "rate_limit_off": {"torque_rate_limit_nm_per_s": 0.0},
    "whole_sum": {"shaping": "whole_sum"},
}
"""What ``--compare-rate-limit`` runs besides the configured shaping."""


def campaign_variants(settings: RunSettings, compare: bool = False) -> dict[str, RunSettings]:
    """The settings a campaign runs, by name: ``as_configured`` and, with ``compare``,
    every variant of :data:`VARIANTS`."""
    variants = {"as_configured": settings}
    if compare:
        variants.update({name: replace(settings, **changes) for name, changes in VARIANTS.items()})
    return variants
