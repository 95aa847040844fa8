"""One probe of the machine's own stalls, pinned to one CPU (:mod:`.fri_pacing`).

For ``DURATION_S`` it waits for each slot of a grid of ``PERIOD_NS`` on CPU ``CPU`` and
notes every wake-up more than half a period late as ``(slot_ns, woke_ns)`` (monotonic
clock), then continues the grid from the wake-up. Prints the list as JSON.

    python -m energy_aware_controller.tools.bench.fri_stall_probe CPU PERIOD_NS DURATION_S PRIORITY
"""
from __future__ import annotations

import argparse
import json
import os
import time

from .measuring_process import freeze_gc, use_fifo_priority, wait_for_slot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cpu", type=int)
    parser.add_argument("period_ns", type=int)
    parser.add_argument("duration_s", type=float)
    parser.add_argument("priority", type=int, help="SCHED_FIFO priority (if allowed)")
    args = parser.parse_args()
    os.sched_setaffinity(0, {args.cpu})
    use_fifo_priority(args.priority)
    freeze_gc()
    period_ns = args.period_ns
    half_ns = period_ns // 2
    slot_ns = time.monotonic_ns()
    end_ns = slot_ns + int(args.duration_s * 1e9)
    late = []
    while slot_ns < end_ns:
        wait_for_slot(slot_ns)
        now_ns = time.monotonic_ns()
        if now_ns - slot_ns > half_ns:
            late.append((slot_ns, now_ns))
            slot_ns = now_ns
        slot_ns += period_ns
    print(json.dumps(late), flush=True)


if __name__ == "__main__":
    main()
