"""The FRI benchmark's measuring processes (floors, probes, minimal clients): their set-up, their command.

Each runs as the bridge's FRI client process does: SCHED_FIFO at the given priority when
the machine allows it (normal scheduling otherwise; the benchmark reports the priority it
asked for), and without the garbage collector, whose pauses would land in the measurement.
"""
from __future__ import annotations

import gc
import os
import sys


def use_fifo_priority(priority: int) -> None:
    """SCHED_FIFO ``priority`` for this process if allowed; normal scheduling otherwise
    (also for ``priority`` 0, which SCHED_FIFO refuses)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        pass


def freeze_gc() -> None:
    """Collect once, move every object to the permanent generation, then stop collecting."""
    gc.collect()
    gc.freeze()
    gc.disable()


def module_command(name: str, *args) -> list[str]:
    """The command that runs the benchmark module ``name`` (of this package) with ``args``:
    ``python -m energy_aware_controller.bench.<name> ARG...``."""
    return [sys.executable, "-m", f"{__package__}.{name}", *(str(a) for a in args)]
