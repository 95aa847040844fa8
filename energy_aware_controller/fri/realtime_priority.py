"""Real-time scheduling for the FRI processes (the bridge's reply loop, the emulator's send loop)."""
from __future__ import annotations

import os


def use_realtime_priority(priority: int, who: str, consequence: str) -> tuple[str, str]:
    """SCHED_FIFO at ``priority`` for this (single-threaded) process: ``(level, text)`` to
    log, ``who`` naming the loop and ``consequence`` what normal scheduling costs it."""
    if priority <= 0:
        return "info", f"{who}normal scheduling (realtime_priority 0)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return "warn", (f"{who}cannot use real-time priority SCHED_FIFO {priority} ({exc}); running with normal "
                        f"scheduling, so {consequence} on a loaded machine (allow it with CAP_SYS_NICE or an "
                        f"rtprio limit of at least {priority}, e.g. in /etc/security/limits.conf)")
    return "info", f"{who}real-time priority SCHED_FIFO {priority}"
