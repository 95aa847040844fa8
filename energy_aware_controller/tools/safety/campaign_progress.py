"""A campaign's progress line: cases done, rate, time left, the worst results so far."""
from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

from .case_job import MAIN_VARIANT

DEFAULT_PROGRESS_EVERY_S = 10.0


class Progress:
    """A line on ``out`` every ``every_s`` seconds and at the end: cases done/total,
    cases per second of this run, time left, the worst penetration and the smallest
    clearance so far (over every variant; the variant is named when it is not the
    configured one)."""

    def __init__(self, total: int, every_s: float = DEFAULT_PROGRESS_EVERY_S, out: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.total, self.every_s, self.out, self.clock = total, every_s, out or sys.stderr, clock
        self.done = 0
        self.resumed = 0
        self.ran = 0
        self.started = clock()
        self._last_line = self.started
        self.worst_penetration = None   # (m, wall, seed, variant)
        self.min_clearance = None

    def _track(self, record: dict) -> None:
        case = record["case"]
        for wall, depth in case["penetration_m"].items():
            if self.worst_penetration is None or depth > self.worst_penetration[0]:
                self.worst_penetration = (depth, wall, record["seed"], record["variant"])
        for wall, clearance in case["clearance_m"].items():
            if clearance is not None and (self.min_clearance is None or clearance < self.min_clearance[0]):
                self.min_clearance = (clearance, wall, record["seed"], record["variant"])

    def add_resumed(self, record: dict) -> None:
        self.done += 1
        self.resumed += 1
        self._track(record)

    def add(self, record: dict) -> None:
        self.done += 1
        self.ran += 1
        self._track(record)
        now = self.clock()
        if now - self._last_line >= self.every_s or self.done == self.total:
            self._last_line = now
            print(self.line(), file=self.out, flush=True)

    @staticmethod
    def _describe(entry) -> str:
        if entry is None:
            return "none yet"
        value, wall, seed, variant = entry
        where = f"seed {seed}" + ("" if variant == MAIN_VARIANT else f", {variant}")
        return f"{1000 * value:.2f} mm ({wall}, {where})"

    def line(self) -> str:
        elapsed = self.clock() - self.started
        rate = self.ran / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s left" if rate > 0 else "time left unknown"
        resumed = f" ({self.resumed} from the report)" if self.resumed else ""
        return (f"[campaign] {self.done}/{self.total} cases{resumed}, {rate:.2f} cases/s, {eta}; "
                f"worst penetration {self._describe(self.worst_penetration)}, "
                f"min clearance {self._describe(self.min_clearance)}")
