"""Timing statistics shared by the benchmark scripts."""
from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import Callable

import numpy as np


def summarize_us(samples_s) -> dict:
    """median, p90, p99, max and mean of durations given in seconds, in microseconds."""
    us = np.asarray(samples_s, dtype=float) * 1e6
    return {"median_us": float(np.median(us)), "p90_us": float(np.percentile(us, 90)),
            "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max()), "mean_us": float(us.mean()),
            "samples": int(us.size)}


def percentile_us(samples_ns, p: float) -> float:
    """The ``p``-th percentile of durations given in nanoseconds, in microseconds: the
    sample of rank round(p/100 · n + 0.5) (1-based, clipped to 1..n) of the n sorted
    samples, so always one of the samples (NaN without samples)."""
    ordered = sorted(samples_ns)
    if not ordered:
        return float("nan")
    index = min(len(ordered) - 1, max(0, int(round(p / 100.0 * len(ordered) + 0.5)) - 1))
    return ordered[index] / 1000.0


def median(values) -> float:
    """The median of ``values`` (the mean of the two middle ones for an even count)."""
    ordered = sorted(values)
    middle = len(ordered) // 2
    return ordered[middle] if len(ordered) % 2 else 0.5 * (ordered[middle - 1] + ordered[middle])


def time_calls(function: Callable[[], object], repetitions: int, warmup: int = 200) -> list[float]:
    """Wall time of each of ``repetitions`` calls (after ``warmup`` untimed ones), seconds."""
    for _ in range(warmup):
        function()
    clock = time.perf_counter
    samples = []
    for _ in range(repetitions):
        start = clock()
        function()
        samples.append(clock() - start)
    return samples


def cpu_time_ticks() -> tuple[int, int]:
    """(steal, total) clock ticks of all CPUs so far, from /proc/stat; (0, 0) without it.

    Steal is the time the hypervisor ran something else while this machine's vCPUs
    wanted to run: on a shared virtual machine it tells a noisy run from a slow program.
    """
    try:
        with open("/proc/stat") as handle:
            fields = [int(v) for v in handle.readline().split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def steal_pct(start: tuple[int, int], end: tuple[int, int]) -> float:
    """Steal as % of all CPU time between two :func:`cpu_time_ticks` readings."""
    total = end[1] - start[1]
    return 100.0 * (end[0] - start[0]) / total if total > 0 else float("nan")


def machine_info() -> dict:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
            "load_average_1_5_15": list(load)}


def write_json(path: str | Path, payload: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2) + "\n")
    return path
