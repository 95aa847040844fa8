"""When the simulated arm's brakes engage and release (ROS-free): the command timeout.

The brakes are on until the first valid command. They engage again when the states
published since the last valid command show ``command_timeout_s`` of sim time
unanswered, each state counting at most one publish period: the steps a sim takes at
once to catch up after it was itself descheduled count as one period, so a stalled sim
is not a silent controller (its answer may be waiting in the queue). The next valid
command releases them.
"""
from __future__ import annotations

import math

ENGAGE = "engage"
RELEASE = "release"
WAITING_FOR_FIRST_COMMAND = "waiting for the first command"


class CommandTimeout:
    """The brake policy of a plant stepped with ``timestep_s`` and published every
    ``steps_per_publish`` steps (see the module docstring)."""

    def __init__(self, command_timeout_s: float, timestep_s: float, steps_per_publish: int):
        self.command_timeout_s = float(command_timeout_s)
        self.steps_per_publish = int(steps_per_publish)
        self.timeout_steps = int(math.floor(command_timeout_s / timestep_s))
        self.command_step: int | None = None  # the step count when the last valid command came
        # sim time (steps) shown in states published since the last valid command, each state
        # counting at most one period; None: a command came after the last state published
        self.unanswered_steps: int | None = None
        self.reason = WAITING_FOR_FIRST_COMMAND  # why the brakes are on ("" while released)

    @property
    def timed_out(self) -> bool:
        """The brakes are (or would be) on because commands stopped, not because none came yet."""
        return self.command_step is not None

    def command_received(self, step_count: int) -> None:
        self.command_step = step_count
        self.unanswered_steps = None

    def state_published(self, step_count: int, published_step: int) -> None:
        """A state of step ``step_count`` goes out; the one before was of ``published_step``."""
        if self.unanswered_steps is None:
            self.unanswered_steps = 0  # the first state since the last command: its time starts now
        else:
            self.unanswered_steps += min(step_count - published_step, self.steps_per_publish)

    def stale(self, step_count: int, published_step: int) -> bool:
        """No command yet, or the unanswered sim time reaches the timeout with this step."""
        return (self.command_step is None
                or (self.unanswered_steps is not None
                    and self.unanswered_steps + min(step_count - published_step,
                                                    self.steps_per_publish) >= self.timeout_steps))

    def before_step(self, braked: bool, step_count: int, published_step: int) -> str | None:
        """:data:`ENGAGE`, :data:`RELEASE` or None for the step about to be taken (the
        reason is kept in :attr:`reason` while the brakes are on)."""
        stale = self.stale(step_count, published_step)
        if stale and not braked:
            self.reason = f"no effort command for {self.command_timeout_s} s (command timeout)"
            return ENGAGE
        if not stale and braked:
            return RELEASE
        return None

    def released(self) -> None:
        self.reason = ""

    def command_age_s(self, step_count: int, dt_ns: int) -> float | None:
        """Sim time since the last valid command (s); None before the first."""
        if self.command_step is None:
            return None
        return (step_count - self.command_step) * dt_ns * 1e-9
