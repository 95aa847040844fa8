"""How well the emulator's send loop keeps its grid of send slots: lateness and gaps (1 µs bins)."""
from __future__ import annotations

from dataclasses import dataclass

from ..histogram import MicrosecondHistogram


@dataclass(frozen=True)
class PacingSummary:
    """How well the send loop kept its grid of slots (see :meth:`.robot.FriRobotEmulator.run`)."""

    period_ms: float
    slots: int  # slots since the start: sent + skipped
    sent: int
    on_time: int  # sent at most half a period after the slot
    late: int  # sent, but more than half a period after the slot
    skipped: int  # slots the loop was too late to send at all
    on_time_share: float  # on_time / slots
    lateness_p99_us: float
    lateness_max_us: float
    gap_p99_us: float  # between consecutive sends
    gap_max_us: float


class Pacing:
    """Lateness of every send against its slot and the gaps between sends (1 µs bins)."""

    def __init__(self, period_s: float):
        self.period_ns = int(round(period_s * 1e9))
        self.lateness = MicrosecondHistogram(20_000)  # beyond 20 ms: the last bin (max stays exact)
        self.gaps = MicrosecondHistogram(20_000)
        self.on_time = self.late = self.skipped = 0
        self._last_send_ns = 0

    def start(self) -> None:
        """A new run: the first send has no gap before it."""
        self._last_send_ns = 0

    def sent(self, slot_ns: int, send_ns: int) -> None:
        lateness_ns = send_ns - slot_ns
        self.lateness.add(lateness_ns)
        if lateness_ns <= self.period_ns // 2:
            self.on_time += 1
        else:
            self.late += 1
        if self._last_send_ns:
            self.gaps.add(send_ns - self._last_send_ns)
        self._last_send_ns = send_ns

    def summary(self) -> PacingSummary:
        sent = self.on_time + self.late
        slots = sent + self.skipped
        lateness_p99, gap_p99 = self.lateness.percentile_us(99), self.gaps.percentile_us(99)
        return PacingSummary(period_ms=self.period_ns / 1e6, slots=slots, sent=sent, on_time=self.on_time,
                             late=self.late, skipped=self.skipped,
                             on_time_share=self.on_time / slots if slots else float("nan"),
                             lateness_p99_us=lateness_p99, lateness_max_us=round(self.lateness.max_us, 1),
                             gap_p99_us=gap_p99, gap_max_us=round(self.gaps.max_us, 1))
