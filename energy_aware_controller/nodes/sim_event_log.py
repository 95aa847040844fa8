"""What the ``sim`` node logs and counts of its plant's session and inputs: the
:class:`..sim.plant_session.SessionEvents` and the commands and pushes not taken, as
throttled log lines (:class:`.node_support.Throttle`) and the counts of the
diagnostics period (:class:`..sim.sim_diagnostics.SimDiagnostics`).

Each severity is logged from its own line: rclpy's logger takes one severity per call site.
"""
from __future__ import annotations

import numpy as np

from ..sim.plant_session import EXTRA_ANSWER, STALE_ANSWER, Refusal, SessionEvents
from ..sim.sim_diagnostics import SimDiagnostics
from .node_support import Throttle


class SimEventLog(SessionEvents):
    """Log lines through ``logger`` (an rclpy logger), counts into ``diagnostics``; the
    lockstep timeout is ``lockstep_timeout_s`` (s)."""

    def __init__(self, logger, throttle: Throttle, diagnostics: SimDiagnostics, lockstep_timeout_s: float):
        self._log = logger
        self._throttle = throttle
        self._diagnostics = diagnostics
        self._lockstep_timeout_s = lockstep_timeout_s

    def _error(self, key: str, text: str) -> None:
        line = self._throttle(key, text)
        if line:
            self._log.error(line)

    def _warn(self, key: str, text: str) -> None:
        line = self._throttle(key, text)
        if line:
            self._log.warn(line)

    def _info(self, key: str, text: str) -> None:
        line = self._throttle(key, text)
        if line:
            self._log.info(line)

    # ------------------------------------------------------------------ inputs
    def command_not_taken(self, outcome: Refusal | str) -> None:
        """A command :meth:`..sim.plant_session.PlantSession.take_command` did not take (or
        one that did not read)."""
        stats = self._diagnostics.stats
        if outcome is STALE_ANSWER:
            stats.stale_answers += 1
        elif outcome is EXTRA_ANSWER:
            stats.extra_answers += 1
        else:
            stats.refused += 1
            stats.last_refusal = outcome.reason
            self._error(outcome.key, f"effort_commands refused: {outcome.text}; keeping the last command")

    def wrench_refused(self, error: Exception) -> None:
        self._error("wrench", f"external_wrench refused: {error}")

    def wrench_taken(self, body: str, force: tuple, torque: tuple) -> None:
        self._info(f"wrench-ok-{body}",
                   f"external wrench on {body}: force {force} N, torque {torque} N m (world, at origin)")

    def joint_torques_refused(self, error: Exception) -> None:
        self._error("joint-torques", f"external_joint_torques refused: {error}")

    def joint_torques_taken(self, data) -> None:
        self._info("joint-torques-ok", f"external joint torques {list(data)} N m")

    # ------------------------------------------------------------------ the session's events
    def brakes_engaged(self, reason: str) -> None:
        self._diagnostics.stats.command_timeouts += 1
        self._log.error(f"{reason}: brakes engaged, holding position")

    def brakes_released(self, reason: str) -> None:
        self._log.info(f"effort commands received: brakes released (were on: {reason})")

    def clamped(self, joints: list[str], commanded_nm: np.ndarray, applied_nm: np.ndarray) -> None:
        stats = self._diagnostics.stats
        stats.clamped_steps += 1
        stats.clamped_joints.update(joints)
        self._warn("clamped", f"effort command clamped to the torque limits on {joints}: "
                              f"commanded {commanded_nm.round(3).tolist()} N m, "
                              f"applied {applied_nm.round(3).tolist()} N m")

    def lockstep_timeout(self, sim_time_s: float) -> None:
        self._diagnostics.stats.lockstep_timeouts += 1
        self._warn("lockstep-timeout",
                   f"lockstep: no answer within {self._lockstep_timeout_s} s to the state at sim time "
                   f"{sim_time_s:.3f} s; publishing it again (sim time waits for the answer)")

    def realtime_lag(self, lag_s: float) -> None:
        self._diagnostics.stats.realtime_overruns += 1
        self._warn("realtime-lag", f"realtime: {lag_s:.3f} s behind the wall clock; "
                                   "skipping ahead (the machine is too slow for real time)")

    def states_dropped(self, count: int) -> None:
        self._diagnostics.stats.dropped_states += count
