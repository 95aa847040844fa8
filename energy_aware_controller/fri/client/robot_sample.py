"""One monitoring message of the robot as plain values (what the ``fri_bridge`` node publishes)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RobotSample:
    """One monitoring message as plain values (what the node publishes)."""

    robot_time_s: float
    sequence_counter: int
    position_rad: np.ndarray
    velocity_rad_per_s: np.ndarray
    measured_torque_nm: np.ndarray | None
    external_torque_nm: np.ndarray | None
    session_state: str
    quality: str
    overlay_torque_nm: np.ndarray | None
    replied: bool
