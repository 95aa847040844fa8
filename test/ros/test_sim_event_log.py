"""What the sim node makes of its session's events and of the inputs it does not take:
the log lines (throttled, by severity) and the diagnostics counts. No DDS: a recording
logger in place of rclpy's."""
import numpy as np
import pytest

from energy_aware_controller.nodes.node_support import Throttle
from energy_aware_controller.nodes.sim_event_log import SimEventLog
from energy_aware_controller.sim.plant_session import EXTRA_ANSWER, STALE_ANSWER, Refusal
from energy_aware_controller.sim.sim_diagnostics import SimDiagnostics

pytestmark = pytest.mark.ros


class Logger:
    def __init__(self):
        self.lines = []

    def error(self, line):
        self.lines.append(("error", line))

    def warn(self, line):
        self.lines.append(("warn", line))

    def info(self, line):
        self.lines.append(("info", line))


@pytest.fixture
def log():
    logger, diagnostics = Logger(), SimDiagnostics()
    return SimEventLog(logger, Throttle(), diagnostics, 1.5), logger, diagnostics


def test_commands_not_taken_are_counted_and_refusals_logged_once_per_period(log):
    events, logger, diagnostics = log
    events.command_not_taken(STALE_ANSWER)
    events.command_not_taken(EXTRA_ANSWER)
    events.command_not_taken(EXTRA_ANSWER)
    assert logger.lines == []
    refusal = Refusal("command-length", "wrong length 3", "3 values, expected 7")
    events.command_not_taken(refusal)
    events.command_not_taken(refusal)
    stats = diagnostics.stats
    assert (stats.stale_answers, stats.extra_answers, stats.refused, stats.last_refusal) == (1, 2, 2, "wrong length 3")
    assert logger.lines == [("error", "effort_commands refused: 3 values, expected 7; keeping the last command")]


def test_the_sessions_events_become_log_lines_and_counts(log):
    events, logger, diagnostics = log
    events.brakes_engaged("no effort command for 0.05 s (command timeout)")
    events.brakes_released("no effort command for 0.05 s (command timeout)")
    events.clamped(["A1"], np.array([500.0] + [0.0] * 6), np.array([176.0] + [0.0] * 6))
    events.lockstep_timeout(1.25)
    events.realtime_lag(0.5)
    events.states_dropped(3)
    stats = diagnostics.stats
    assert (stats.command_timeouts, stats.clamped_steps, stats.clamped_joints, stats.lockstep_timeouts,
            stats.realtime_overruns, stats.dropped_states) == (1, 1, {"A1"}, 1, 1, 3)
    assert logger.lines == [
        ("error", "no effort command for 0.05 s (command timeout): brakes engaged, holding position"),
        ("info", "effort commands received: brakes released (were on: no effort command for 0.05 s "
                 "(command timeout))"),
        ("warn", "effort command clamped to the torque limits on ['A1']: commanded [500.0, 0.0, 0.0, 0.0, 0.0, "
                 "0.0, 0.0] N m, applied [176.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] N m"),
        ("warn", "lockstep: no answer within 1.5 s to the state at sim time 1.250 s; publishing it again "
                 "(sim time waits for the answer)"),
        ("warn", "realtime: 0.500 s behind the wall clock; skipping ahead (the machine is too slow for real time)"),
    ]


def test_pushes_taken_and_refused_are_logged(log):
    events, logger, _ = log
    events.wrench_refused(ValueError("body 'world' is the world and cannot be pushed"))
    events.wrench_taken("link_7", (5.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    events.joint_torques_refused(ValueError("external joint torques must be finite, got [inf]"))
    events.joint_torques_taken([0.5, 0.5])
    assert logger.lines == [
        ("error", "external_wrench refused: body 'world' is the world and cannot be pushed"),
        ("info", "external wrench on link_7: force (5.0, 0.0, 0.0) N, torque (0.0, 0.0, 0.0) N m (world, at origin)"),
        ("error", "external_joint_torques refused: external joint torques must be finite, got [inf]"),
        ("info", "external joint torques [0.5, 0.5] N m"),
    ]
