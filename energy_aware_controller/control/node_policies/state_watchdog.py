"""The controller node's watchdog rules on its ``joint_states`` (ROS-free).

When states stop for longer than ``watchdog_timeout_s`` (wall time) the node stops
commanding; it looks every :func:`watchdog_period_s`. When they return after a short
stall of a braked arm, :func:`goal_kept_after_stall` says whether the user's goal is
given back to the re-activated loop.
"""
from __future__ import annotations


def watchdog_period_s(timeout_s: float) -> float:
    """How often the watchdog looks: a quarter of its timeout, within 1-100 ms (the check
    costs an executor wake-up; a quarter of the timeout finds a stop within 1.25 timeouts,
    and looking more often would spend CPU for nothing)."""
    return min(max(timeout_s / 4.0, 0.001), 0.1)


def goal_kept_after_stall(gap_s: float, moved_rad: float, hold_timeout_s: float, tolerance_rad: float) -> bool:
    """After a stall of ``gap_s`` of state time (0 < gap_s <= ``hold_timeout_s``) across
    which no joint moved more than ``tolerance_rad`` (``moved_rad`` is the largest joint
    motion): the robot or sim held the arm with its brakes, so the goal is kept."""
    return 0.0 < gap_s <= hold_timeout_s and moved_rad <= tolerance_rad
