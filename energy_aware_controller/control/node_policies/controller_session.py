"""The controller node's bookkeeping of its ``joint_states`` (ROS-free).

The node hands in what each state brought and what it answered; this keeps:

* **Repeated states.** A state identical to the last one answered (a lockstep sim
  repeats a state it got no answer to) is answered with the same command again,
  without a tick, while the node commands.
* **The watchdog.** When states stop for longer than ``watchdog_timeout_s`` (wall
  time, counted from the end of the last tick) the node is stale: it stops commanding
  and suspends the loop (:meth:`~.control_loop.ControlLoop.suspend`), remembering the
  last state and the user's goal.
* **Keeping the goal after a stall.** When the loop re-activates after such a stop,
  the goal is given back if the stall lasted at most ``goal_hold_timeout_s`` of state
  time and no joint moved more than ``goal_hold_tolerance_rad``
  (:func:`~.state_watchdog.goal_kept_after_stall`: a braked arm).
* **What diagnostics report** (:mod:`.controller_diagnostics`): the counts, the tick
  times, the largest gap between states, the state-stamp periods, the last problem.

It says what to log as lines (the activation, the resumption, the watchdog's stop);
the node logs them.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..control_loop import ControlLoop, LoopStep
from .controller_health import StatePeriodMonitor
from .state_watchdog import goal_kept_after_stall

COUNTS = ("ticks", "refused_states", "refused_goals", "goals", "watchdog_stops", "repeated_states",
          "goals_kept_after_stall")


class ControllerSession:
    """The node's state around its :class:`~.control_loop.ControlLoop` (see the module docstring).

    ``settings``: the node's own parameters (``watchdog_timeout_s``,
    ``goal_hold_timeout_s``, ``goal_hold_tolerance_rad`` are read here); the node
    replaces it when they change. Times are ``time.monotonic()`` seconds.
    """

    def __init__(self, loop: ControlLoop, settings: Mapping[str, Any]):
        self.loop = loop
        self.settings = settings
        self.stale = True  # not commanding: no state yet, or the watchdog stopped
        self.last_problem = "no joint_states received yet"
        self.last_step: LoopStep | None = None
        self.last_arrival_s: float | None = None  # the end of the last tick, or a repeated state's arrival
        self.counts = dict.fromkeys(COUNTS, 0)
        self.state_periods = StatePeriodMonitor()  # state-stamp steps between ticks (controller_health.py)
        self._tick_times_s: list[float] = []
        self._max_state_gap_s = 0.0  # largest wall-time gap between states this diagnostics period
        self._last_state_raw: bytes | None = None  # the state last answered, and the answer
        self._last_command: bytes | None = None
        # the last state (stamp, q) and, from a watchdog stop until the next tick, the goal then
        self._last_state: tuple[float, np.ndarray] | None = None
        self._stalled: tuple[float, np.ndarray, object] | None = None

    # -- per state -------------------------------------------------------------------------------
    def repeated_answer(self, raw: bytes) -> bytes | None:
        """The command last sent if ``raw`` is the state it answered (send it again, no
        tick), else None."""
        if raw == self._last_state_raw and self._last_command is not None and not self.stale:
            return self._last_command
        return None

    def repeated(self, arrival_s: float) -> None:
        """A repeated state arrived at ``arrival_s`` and was answered again."""
        self.last_arrival_s = arrival_s
        self.counts["repeated_states"] += 1

    def answered(self, raw: bytes, command: bytes) -> None:
        """``command`` went out as the answer to the state ``raw``."""
        self._last_state_raw, self._last_command = raw, command

    def ticked(self, step: LoopStep, stamp_s: float, q_rad: np.ndarray, arrival_s: float, now_s: float) -> str:
        """Book the tick of the state stamped ``stamp_s`` that arrived at ``arrival_s``
        (its command sent by ``now_s``); returns the line to log ("" for none): the
        activation, the goal kept after a stall, or the resumption across a stall."""
        was_stale = self.stale
        stalled, self._stalled = self._stalled, None
        if self._last_state is not None and not step.activated:
            self.state_periods.add(stamp_s - self._last_state[0])
        self._last_state = (stamp_s, q_rad)
        if self.last_arrival_s is not None and not was_stale:
            self._max_state_gap_s = max(self._max_state_gap_s, arrival_s - self.last_arrival_s)
        # the watchdog counts from the end of this tick: a slow tick (a cold first one on a
        # loaded machine) is no gap in the states
        self.last_arrival_s = now_s
        self.stale = False
        self.last_step = step
        if step.activated:
            line = self._keep_goal_after_stall(stalled, stamp_s, q_rad) if stalled is not None else ""
            if line:
                return line
            loop = self.loop
            verb = "resuming" if was_stale and self.counts["ticks"] else "active"
            return (f"{verb}: holding {'the goal' if loop.has_user_goal else 'the current pose'} "
                    f"{np.round(loop.goal.position_m, 4).tolist()} m, stiffness ramping in over "
                    f"{loop.controller.config.stiffness_ramp_s} s")
        if was_stale:
            return ("resuming: the state clock continued across the gap (the source stalled, no robot "
                    "time was lost), keeping the goal")
        return ""

    def tick_done(self, tick_time_s: float) -> None:
        """The tick booked last took ``tick_time_s`` from the state's arrival to its end."""
        self.counts["ticks"] += 1
        self._tick_times_s.append(tick_time_s)

    def _keep_goal_after_stall(self, stalled: tuple[float, np.ndarray, object], stamp_s: float,
                               q_rad: np.ndarray) -> str:
        """After a stall shorter than goal_hold_timeout_s of state time across which no joint
        moved more than goal_hold_tolerance_rad (the robot or sim held the arm with its
        brakes), give the re-activated loop its goal back (the stiffness ramps in again);
        returns the line to log, "" when the goal is not kept."""
        stopped_s, stopped_q, goal = stalled
        gap_s = stamp_s - stopped_s
        moved_rad = float(np.max(np.abs(q_rad - stopped_q)))
        if goal is None or not goal_kept_after_stall(gap_s, moved_rad, self.settings["goal_hold_timeout_s"],
                                                     self.settings["goal_hold_tolerance_rad"]):
            return ""
        self.loop.set_goal(goal)
        self.counts["goals_kept_after_stall"] += 1
        return (f"resuming after a stall of {1000 * gap_s:.0f} ms of state time: the arm moved "
                f"{moved_rad:.4f} rad at most, keeping the goal "
                f"{np.round(goal.position_m, 4).tolist()} m, stiffness ramping in over "
                f"{self.loop.controller.config.stiffness_ramp_s} s")

    # -- timers ------------------------------------------------------------------------------------
    def watchdog(self, now_s: float) -> str:
        """Stop commanding when the last state is older than ``watchdog_timeout_s``:
        returns the error line to log then, else ""."""
        if self.stale or self.last_arrival_s is None:
            return ""
        age_s = now_s - self.last_arrival_s
        timeout_s = self.settings["watchdog_timeout_s"]
        if age_s <= timeout_s:
            return ""
        self.stale = True
        if self._last_state is not None:
            self._stalled = (*self._last_state, self.loop.goal if self.loop.has_user_goal else None)
        self.loop.suspend(resume_within_s=timeout_s)
        self.counts["watchdog_stops"] += 1
        return (f"joint_states stopped {1000 * age_s:.0f} ms ago (watchdog "
                f"{1000 * timeout_s:.0f} ms): stopped commanding")

    def states_flowing(self, now_s: float, within_s: float) -> bool:
        """Commanding, with the last state less than ``within_s`` old."""
        return not self.stale and self.last_arrival_s is not None and now_s - self.last_arrival_s < within_s

    def take_period(self) -> tuple[np.ndarray, float]:
        """(the tick times in s, the largest gap between states in s) since the last call;
        both start over."""
        times = np.asarray(self._tick_times_s)
        self._tick_times_s = []
        gap_s, self._max_state_gap_s = self._max_state_gap_s, 0.0
        return times, gap_s
