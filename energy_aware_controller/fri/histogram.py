"""Durations in 1 µs bins: the FRI client's turnaround and the robot emulator's send
lateness, gaps and reply latency are all counted with it.

Neutral between the two sides of the wire (the client, ``client.py``, and the robot
emulator, ``emulator/``), which both import it from here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class MicrosecondHistogram:
    """Times in 1 µs bins up to ``range_us`` (beyond: the last bin); exact to 1 µs
    percentiles over the whole run, exact maximum. Percentiles cost one pass over
    the bins: keep ``range_us`` small where they are computed often."""

    def __init__(self, range_us: int = 20_000) -> None:
        self.range_us = int(range_us)
        self.bins = np.zeros(self.range_us + 1, dtype=np.int64)
        self.count = 0
        self.max_us = 0.0

    def add(self, ns: int) -> None:
        us = max(ns, 0) / 1000.0
        self.bins[min(int(us), self.range_us)] += 1
        self.count += 1
        if us > self.max_us:
            self.max_us = us

    def percentile_us(self, p: float) -> float:
        """Upper edge of the bin holding the p-th percentile (nan when empty)."""
        return self.percentiles_us(p)[0]

    def percentiles_us(self, *ps: float) -> list[float]:
        """:meth:`percentile_us` for several p at the cost of one."""
        if self.count == 0:
            return [float("nan")] * len(ps)
        cumulative = np.cumsum(self.bins)
        return [float(np.searchsorted(cumulative, max(int(np.ceil(p / 100.0 * self.count)), 1)) + 1) for p in ps]

    def summary(self) -> "MicrosecondSummary":
        p50, p99 = self.percentiles_us(50, 99)
        return MicrosecondSummary(p50_us=p50, p99_us=p99, max_us=round(self.max_us, 1), count=self.count)


@dataclass(frozen=True)
class MicrosecondSummary:
    """Percentiles and maximum of a :class:`MicrosecondHistogram` over the whole run, µs
    (the FRI client's turnaround recvfrom returned → sendto returned, the emulator's
    send lateness, ...)."""

    p50_us: float = float("nan")
    p99_us: float = float("nan")
    max_us: float = 0.0
    count: int = 0
