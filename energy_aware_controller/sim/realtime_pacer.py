"""Real-time pacing of the simulated plant (ROS-free): when the next state is due on the
steady clock, how many steps a deadline takes, and the wait for it.

* **Deadlines.** States are due on the grid of publish periods from the start, but at
  least 0.9 periods after the last publish: a state published late does not make the
  next one early (a robot's cycle does not shorten to make up for a late one, and the
  controller keeps nearly a whole period to answer); a late publish is made up by at
  most a tenth of a period per state.
* **Steps per deadline.** A deadline publishes the state of at least one period, more
  steps only when a whole step more is overdue (counting steps by the wall clock alone
  would make a deadline that comes a little early do nothing and the next one take two).
  Steps already taken ahead (on a command) count. Catching up, the steps taken at once
  are published as one state, the newest: an older one would be stale before anyone
  read it (and its answer late). More than :data:`MAX_LAG_S` behind, the pacer gives up
  catching up and starts its grid again from now.
* **Waiting.** The caller's event wait (an executor's ``spin_once``) runs until just
  before the deadline, by ``wake_early_s``, learnt from how late its timed waits return
  (fast up, slow down: a high percentile of the lateness, not its mean); the rest is
  waited out on the clock, so states go out on time.
"""
from __future__ import annotations

import time
from typing import Callable

MAX_LAG_S = 0.1
MIN_PUBLISH_INTERVAL_PERIODS = 0.9
WAKE_EARLY_START_S = 100e-6
WAKE_EARLY_MAX_S = 300e-6
WAKE_EARLY_UP, WAKE_EARLY_DOWN = 0.2, 0.01


class DeadlinePlan:
    """What one deadline does: step up to ``target_step``; ``dropped_states`` states of the
    steps taken at once are not published; ``lag_s`` is how far behind the pacer was when
    it gave up catching up (None when it did not)."""

    __slots__ = ("target_step", "dropped_states", "lag_s")

    def __init__(self, target_step: int, dropped_states: int, lag_s: float | None):
        self.target_step = target_step
        self.dropped_states = dropped_states
        self.lag_s = lag_s


class RealtimePacer:
    """Deadlines and steps of a plant published every ``steps_per_publish`` steps of
    ``timestep_s`` (see the module docstring); ``clock`` is the steady clock (s)."""

    def __init__(self, timestep_s: float, steps_per_publish: int, clock: Callable[[], float] = time.monotonic):
        self.timestep_s = float(timestep_s)
        self.steps_per_publish = int(steps_per_publish)
        self.clock = clock
        self.wall_start = clock()          # where the grid starts (steady clock, s)
        self.steps_at_wall_start = 0       # the step count at wall_start
        self.last_publish_wall = self.wall_start
        self.published_step = 0            # the step count of the last state published
        self.wake_early_s = WAKE_EARLY_START_S

    def published(self, step_count: int, wall_s: float) -> None:
        """A state of step ``step_count`` went out at ``wall_s``."""
        self.published_step = step_count
        self.last_publish_wall = wall_s

    def next_deadline(self) -> float:
        """When the next state is due (steady clock, s)."""
        period_s = self.steps_per_publish * self.timestep_s
        grid = self.wall_start + (self.published_step - self.steps_at_wall_start) * self.timestep_s + period_s
        return max(grid, self.last_publish_wall + MIN_PUBLISH_INTERVAL_PERIODS * period_s)

    def plan(self, step_count: int) -> DeadlinePlan:
        """The steps a deadline reached now takes, with ``step_count`` steps taken so far."""
        n = self.steps_per_publish
        overdue = int((self.clock() - self.wall_start) / self.timestep_s)
        ahead = step_count - self.published_step
        due = max(overdue - (step_count - self.steps_at_wall_start), n - ahead)
        lag_s = None
        if due > int(MAX_LAG_S / self.timestep_s):
            lag_s = due * self.timestep_s
            self.wall_start = self.clock()
            self.steps_at_wall_start = self.published_step
            due = n - ahead
        target = step_count + due
        target += -target % n  # states go out every n steps
        return DeadlinePlan(target, max(0, (target - self.published_step) // n - 1), lag_s)

    def run(self, wait_for_events: Callable[[float], None], seconds: float, on_deadline: Callable[[], None],
            stopping: Callable[[], bool]) -> None:
        """For ``seconds``: ``wait_for_events(timeout_s)`` until just before each deadline,
        the rest waited out on the clock, then ``on_deadline()``; until ``stopping()``."""
        end = self.clock() + seconds
        while not stopping():
            now = self.clock()
            if now >= end:
                return
            deadline = self.next_deadline()
            wait = deadline - now - self.wake_early_s
            if wait > 0.0:
                wait_for_events(min(wait, end - now))
                late = self.clock() - (now + wait)
                if late > 0.0:  # the wait returned late (an event returns it early)
                    gain = WAKE_EARLY_UP if late > self.wake_early_s else WAKE_EARLY_DOWN
                    self.wake_early_s += gain * (min(late, WAKE_EARLY_MAX_S) - self.wake_early_s)
                continue
            while self.clock() < deadline:
                pass
            on_deadline()
