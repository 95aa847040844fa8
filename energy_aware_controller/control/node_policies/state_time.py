"""The tick time of a ``joint_states`` message, from its header stamp (ROS-free).

* A **non-zero stamp** is the tick time.
* A **zero stamp** (sec = nanosec = 0) is ROS's "not stamped": the tick time is the
  node clock's (``use_sim_time`` honoured), for sources that never stamp their states.
* A **zero stamp after a stamped state** is time 0 of a source that stamps its states
  and started its clock over: a simulator restarted at t = 0. Its time goes back, so the
  loop re-activates holding the pose it finds (:class:`~..control_loop.ControlLoop`).
  The node clock would be wrong there: under ``use_sim_time`` it still reads the old
  run's last ``/clock`` (a sim publishes ``/clock`` after the state of the same step), so
  the new run's first state would look like the old run resuming after a stall, and the
  loop would take up the old run's goal from the new run's pose.
"""
from __future__ import annotations

from typing import Callable


class StateTime:
    """Reads the tick time of each state's stamp (see the module docstring)."""

    def __init__(self) -> None:
        self.source_stamps = False  # the last state carried a non-zero stamp

    def of(self, sec: int, nanosec: int, node_clock_ns: Callable[[], int]) -> tuple[float, int, int]:
        """(tick time in s, its sec, its nanosec) of a state stamped ``sec``.``nanosec``;
        ``node_clock_ns`` (the node clock in ns) is called only for an unstamped state."""
        if sec or nanosec:
            self.source_stamps = True
            return sec + nanosec * 1e-9, sec, nanosec
        if self.source_stamps:
            return 0.0, 0, 0
        now_ns = node_clock_ns()
        sec, nanosec = divmod(now_ns, 1_000_000_000)
        return now_ns * 1e-9, sec, nanosec
