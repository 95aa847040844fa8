"""A child process of a node, from the child's side: what the FRI client's and the FRI
robot emulator's processes share (:mod:`.client.process_main`, :mod:`.emulator.process`;
the node's side is :mod:`.child_process`).

* :func:`die_with_parent`: the kernel sends SIGKILL when the node's thread that started
  the child ends (Linux ``PR_SET_PDEATHSIG``), and a parent already gone ends it at once;
* :class:`PeriodicWork`: when the child's loop reports (every ``report_period_s``),
  whether the parent still lives (checked with each report: where ``prctl`` is missing
  this is what ends the child), and when the cyclic garbage collector runs (it is
  disabled in the children and run between two cycles instead).
"""
from __future__ import annotations

import ctypes
import gc
import os
import signal

PR_SET_PDEATHSIG = 1
PR_SET_TIMERSLACK = 29


def prctl(option: int, value: int) -> bool:
    """``prctl(option, value)``; False where there is none (not Linux)."""
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def die_with_parent(parent_pid: int) -> None:
    """SIGKILL from the kernel when the parent's starting thread ends; exit now (code 0)
    if the parent ``parent_pid`` died before that took effect."""
    prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(0)


class PeriodicWork:
    """The child's periodic work on the monotonic clock (see the module docstring)."""

    def __init__(self, parent_pid: int, report_period_s: float, collection_period_s: float = 1.0,
                 on_parent_gone=lambda: None):
        self.parent_pid = parent_pid
        self.on_parent_gone = on_parent_gone
        self.report_period_s = float(report_period_s)
        self.collection_period_s = float(collection_period_s)
        self._next_report_s = 0.0
        self._next_collection_s = 0.0

    def report_due(self, now_s: float) -> bool:
        """A report is due at ``now_s`` (the next one is then a period later) and the
        parent lives; a parent gone calls ``on_parent_gone`` instead."""
        if now_s < self._next_report_s:
            return False
        self._next_report_s = now_s + self.report_period_s
        if not self.parent_alive():
            self.on_parent_gone()
            return False
        return True

    def parent_alive(self) -> bool:
        return os.getppid() == self.parent_pid

    def collect_if_due(self, now_s: float) -> None:
        """Run the garbage collector if a collection period has passed since the last."""
        if now_s >= self._next_collection_s:
            self._next_collection_s = now_s + self.collection_period_s
            gc.collect()
