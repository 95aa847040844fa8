"""What the simulated plant reports on ``/diagnostics`` (ROS-free): the counts of what
went wrong since the last report, the level and the key/value pairs.

Levels (diagnostic_msgs/DiagnosticStatus): OK; WARN when commands were clamped or
refused, lockstep steps timed out, real time was not kept (fell behind, or dropped
states catching up), or the brakes are on waiting for the first command; ERROR while
braked because commands stopped, and for a report period in which the command timeout
engaged them.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

OK, WARN, ERROR = 0, 1, 2


class SimStats:
    """What happened since the last report."""

    def __init__(self, wall_start: float):
        self.wall_start = wall_start
        self.sim_start_s: float | None = 0.0
        self.clamped_steps = 0
        self.clamped_joints: set[str] = set()
        self.refused = 0
        self.last_refusal = ""
        self.lockstep_timeouts = 0
        self.command_timeouts = 0
        self.realtime_overruns = 0
        self.stale_answers = 0
        self.extra_answers = 0
        self.dropped_states = 0  # real time: states computed while catching up but not published


@dataclass(frozen=True)
class SimSnapshot:
    """The plant's state a report shows beside the counts."""

    clock_mode: str
    sim_time_s: float
    braked: bool
    brake_reason: str
    brake_timed_out: bool            # braked because commands stopped (not waiting for the first)
    command_age_s: float | None      # None: no command yet
    paused: bool
    pending_inputs: int
    late_inputs: int
    max_input_lateness_s: float
    external_wrench_bodies: tuple[str, ...]
    external_joint_torques_nm: list


class SimDiagnostics:
    """The counts of the current report period, and the report that closes it."""

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self.clock = clock
        self.stats = SimStats(clock())

    def report(self, snapshot: SimSnapshot) -> tuple[int, str, dict[str, str]]:
        """(level, message, values) of the period now ending; a new period starts."""
        stats, self.stats = self.stats, SimStats(self.clock())
        now = self.clock()
        wall_s = now - stats.wall_start
        sim_s = snapshot.sim_time_s - stats.sim_start_s if stats.sim_start_s is not None else 0.0
        rtf = sim_s / wall_s if wall_s > 0 else 0.0
        self.stats.sim_start_s = snapshot.sim_time_s
        self.stats.wall_start = now
        problems = []
        level = OK
        if snapshot.braked:
            problems.append(f"braked: {snapshot.brake_reason}")
            level = max(level, ERROR if snapshot.brake_timed_out else WARN)
        for count, text in ((stats.clamped_steps, f"clamped {stats.clamped_steps} steps on "
                             f"{sorted(stats.clamped_joints)}"),
                            (stats.refused, f"refused {stats.refused} commands ({stats.last_refusal})"),
                            (stats.lockstep_timeouts, f"{stats.lockstep_timeouts} lockstep timeouts"),
                            (stats.realtime_overruns, "fell behind real time"),
                            (stats.dropped_states, f"dropped {stats.dropped_states} states catching up with "
                             "real time")):
            if count:
                problems.append(text)
                level = max(level, WARN)
        if stats.command_timeouts:
            level = ERROR
        command_age = "never" if snapshot.command_age_s is None else f"{snapshot.command_age_s:.4f}"
        values = {
            "clock_mode": snapshot.clock_mode,
            "sim_time_s": f"{snapshot.sim_time_s:.6f}",
            "real_time_factor": f"{rtf:.3f}",
            "braked": str(snapshot.braked),
            "command_age_s": command_age,
            "clamped_steps": str(stats.clamped_steps),
            "clamped_joints": ",".join(sorted(stats.clamped_joints)),
            "refused_commands": str(stats.refused),
            "lockstep_timeouts": str(stats.lockstep_timeouts),
            "stale_answers": str(stats.stale_answers),
            "extra_answers": str(stats.extra_answers),
            "paused": str(snapshot.paused),
            "pending_inputs": str(snapshot.pending_inputs),
            "late_inputs": str(snapshot.late_inputs),
            "max_input_lateness_s": f"{snapshot.max_input_lateness_s:.4f}",
            "command_timeouts": str(stats.command_timeouts),
            "dropped_states": str(stats.dropped_states),
            "external_wrench_bodies": ",".join(snapshot.external_wrench_bodies),
            "external_joint_torques_nm": str(snapshot.external_joint_torques_nm),
        }
        return level, "; ".join(problems) if problems else "running", values
