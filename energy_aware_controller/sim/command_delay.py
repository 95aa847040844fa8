"""A transport delay of whole control ticks between the controller and the plant.

``CommandDelay(n, d)`` holds the last ``d`` commands: the command pushed at tick k is
applied at tick k + d. Before ``d`` commands have been pushed the first one is applied
(the plant holds the first command rather than receiving nothing: a real robot that
has not yet received a command keeps its brakes or its hold, and a zero torque would
drop the arm). ``d = 0`` applies every command at once.

It models what a loop's delay does to stability (``control/loop_stability.py``): in the
sim's lockstep mode the answer to the state of tick k drives the step from k to k+1
(d = 0); a real-time loop whose answer comes after the next state (a late reply, or
FRI's one-cycle turnaround) acts one tick later (d = 1).
"""
from __future__ import annotations

import numpy as np

from ..errors import ConfigError

MAX_DELAY_TICKS = 10


class CommandDelay:
    """FIFO of ``delay_ticks`` commands (see the module docstring)."""

    def __init__(self, n_joints: int, delay_ticks: int):
        if isinstance(delay_ticks, bool) or int(delay_ticks) != delay_ticks or not 0 <= delay_ticks <= MAX_DELAY_TICKS:
            raise ConfigError(f"command delay must be a whole number of ticks in [0, {MAX_DELAY_TICKS}], "
                              f"got {delay_ticks!r}")
        self.n_joints = int(n_joints)
        self.delay_ticks = int(delay_ticks)
        self._queue = np.zeros((self.delay_ticks + 1, self.n_joints))
        self._pushed = 0

    def reset(self) -> None:
        self._pushed = 0

    def push(self, command_nm) -> np.ndarray:
        """Take this tick's command; return the one to apply this tick (a copy)."""
        command = np.asarray(command_nm, dtype=float)
        if command.shape != (self.n_joints,):
            raise ConfigError(f"command must have {self.n_joints} values, got shape {command.shape}")
        if self.delay_ticks == 0:
            return command.copy()
        if self._pushed == 0:
            self._queue[:] = command  # until d commands came, the first one is held
        slot = self._pushed % (self.delay_ticks + 1)
        self._queue[slot] = command
        self._pushed += 1
        return self._queue[(slot + 1) % (self.delay_ticks + 1)].copy()
