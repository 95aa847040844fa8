"""The pacing benchmark's floor: a bare Python loop keeping the 1 ms grid (:mod:`.fri_pacing`).

For ``DURATION_S`` it waits for each slot of a grid of ``PERIOD_NS`` (``select`` with a
time-out, as the emulator does) and notes how late it woke: on time (at most half a
period after the slot), late, or skipped (slots it was more than half a period past when
it got to them). Prints ``{"on_time", "late", "skipped", "lateness_ns"}`` as JSON — what
this machine lets any Python process at that priority keep, without the emulator's work.

    python -m energy_aware_controller.tools.bench.fri_pacing_floor PERIOD_NS DURATION_S PRIORITY
"""
from __future__ import annotations

import argparse
import json
import time

from .measuring_process import freeze_gc, use_fifo_priority, wait_for_slot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("period_ns", type=int)
    parser.add_argument("duration_s", type=float)
    parser.add_argument("priority", type=int, help="SCHED_FIFO priority (if allowed)")
    args = parser.parse_args()
    use_fifo_priority(args.priority)
    freeze_gc()
    period_ns = args.period_ns
    half_ns = period_ns // 2
    slot_ns = time.monotonic_ns()
    end_ns = slot_ns + int(args.duration_s * 1e9)
    on_time = late = skipped = 0
    lateness_ns = []
    while slot_ns < end_ns:
        wait_for_slot(slot_ns)
        late_ns = time.monotonic_ns() - slot_ns
        lateness_ns.append(late_ns)
        if late_ns <= half_ns:
            on_time += 1
        else:
            late += 1
        slot_ns += period_ns
        behind_ns = time.monotonic_ns() - slot_ns
        if behind_ns > half_ns:
            missed = behind_ns // period_ns + (behind_ns % period_ns > half_ns)
            skipped += missed
            slot_ns += missed * period_ns
    print(json.dumps({"on_time": on_time, "late": late, "skipped": skipped, "lateness_ns": lateness_ns}), flush=True)


if __name__ == "__main__":
    main()
