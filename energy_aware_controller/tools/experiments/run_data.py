"""One experiment run as plain arrays: what the analysis and the figures read.

Built from a recorded MCAP file (:mod:`.mcap_input`).
Times are in s (simulation time), every series with its own time axis because topics
arrive at their own rates. Joint arrays are ordered like ``joint_names``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class TimeSeries:
    """Samples ``values`` (N, K) at ``time_s`` (N,), columns named by ``labels``."""

    time_s: np.ndarray
    values: np.ndarray
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.time_s = np.asarray(self.time_s, dtype=float).reshape(-1)
        values = np.asarray(self.values, dtype=float)
        if values.ndim == 1:
            values = values.reshape(-1, 1)
        if values.shape[0] != self.time_s.shape[0]:
            raise ValueError(f"{values.shape[0]} samples for {self.time_s.shape[0]} times")
        self.values = values
        self.labels = tuple(self.labels)

    def __len__(self) -> int:
        return self.time_s.shape[0]

    def column(self, label: str) -> np.ndarray:
        try:
            return self.values[:, self.labels.index(label)]
        except ValueError:
            raise KeyError(f"no column {label!r}; have {list(self.labels)}") from None

    def has(self, label: str) -> bool:
        return label in self.labels

    def at(self, time_s: np.ndarray) -> np.ndarray:
        """Values linearly interpolated at ``time_s`` (held beyond the ends)."""
        time_s = np.asarray(time_s, dtype=float)
        return np.column_stack([np.interp(time_s, self.time_s, self.values[:, k])
                                for k in range(self.values.shape[1])])

    @classmethod
    def empty(cls, labels=()) -> "TimeSeries":
        return cls(np.zeros(0), np.zeros((0, len(labels))), labels)


@dataclass
class RunData:
    """Everything recorded in one run that the analysis uses."""

    joint_names: tuple[str, ...]
    joint_positions: TimeSeries            # q (rad), labels = joint names
    joint_velocities: TimeSeries           # q̇ (rad/s)
    energy: TimeSeries                     # the ~/energy layout (docs/design.md §1)
    flange: TimeSeries                     # ~/current_pose position: x, y, z (m)
    goal: TimeSeries                       # goal_pose position: x, y, z (m)
    constraints: TimeSeries                # ~/constraints: distance:P, sigma:P, tau_jla:J, tau_cc:J
    wrench_pushes: dict[str, TimeSeries] = field(default_factory=dict)  # link -> force x, y, z (N)
    joint_torque_pushes: TimeSeries | None = None                      # external joint torques
    source: str = ""
    effort_commands: TimeSeries | None = None  # effort_commands (N m), labels = joint names

    @property
    def start_s(self) -> float:
        return float(self.joint_positions.time_s[0]) if len(self.joint_positions) else 0.0

    @property
    def end_s(self) -> float:
        return float(self.joint_positions.time_s[-1]) if len(self.joint_positions) else 0.0


XYZ = ("x", "y", "z")
