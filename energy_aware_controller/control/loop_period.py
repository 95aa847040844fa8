"""The loop period the stability caps assume (an addition to the paper; :mod:`.loop_stability`).

Every cap of :mod:`.loop_stability` normalises a gain with the loop's period Δt
(α = b Δt / m, κ = k Δt² / m). The configured ``loop_period_s`` is the period of the
deployment (the sim's publish period, FRI's send period). When the states come further
apart than that in state time — a real-time sim that fell behind and drops states, a
loop that answers only every other state — each command acts for longer than the caps
assumed, every normalised gain grows by the same factor, and at twice the period a loop
capped with a gain margin of 2 sits on the edge of stability: a loaded machine then
turns a wall contact into a limit cycle.

:class:`AssumedLoopPeriod` keeps the caps' period at the longer of the configured one
and the median step of the last ``WINDOW`` state stamps (recomputed every ``EVERY``
states; a median within ``SLACK`` of the configured period, the stamps' round-off and
jitter, leaves the configured one). A median over 50 states follows a lasting slow-down within ~0.1–0.2 s and
ignores single late states; the caps only ever become stricter than configured, never
looser, so a fast machine keeps the configured gains.
"""
from __future__ import annotations

import math
import statistics
from collections import deque

import numpy as np

WINDOW = 50   # state-stamp steps the median is taken over
EVERY = 10    # recompute every this many steps
SLACK = 0.02  # a median within this share above the configured period is the configured period


class AssumedLoopPeriod:
    """``max(configured, median of the recent state periods)`` (s)."""

    def __init__(self, configured_s: float, window: int = WINDOW, every: int = EVERY):
        if not (np.isfinite(configured_s) and configured_s > 0.0):
            raise ValueError(f"configured loop period must be finite and > 0 s, got {configured_s!r}")
        if window < 1 or every < 1:
            raise ValueError(f"window and every must be >= 1, got {window!r}, {every!r}")
        self.configured_s = float(configured_s)
        self._steps: deque[float] = deque(maxlen=int(window))
        self._every = int(every)
        self._since = 0
        self.assumed_s = self.configured_s

    def add(self, step_s: float) -> bool:
        """One state-time step (s; ignored unless finite and > 0). Returns True when
        :attr:`assumed_s` changed."""
        if not (math.isfinite(step_s) and step_s > 0.0):
            return False
        self._steps.append(float(step_s))
        self._since += 1
        if self._since < self._every:
            return False
        self._since = 0
        median = float(statistics.median(self._steps))
        assumed = median if median > self.configured_s * (1.0 + SLACK) else self.configured_s
        changed = assumed != self.assumed_s
        self.assumed_s = assumed
        return changed

    def reset(self) -> bool:
        """Forget the steps (a restarted source). Returns True when :attr:`assumed_s` changed."""
        self._steps.clear()
        self._since = 0
        changed = self.assumed_s != self.configured_s
        self.assumed_s = self.configured_s
        return changed
