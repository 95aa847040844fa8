"""g(q) with one pinocchio ``Data`` kept between calls (the FRI loops call it every cycle)."""
from __future__ import annotations

from typing import Callable

import numpy as np
import pinocchio as pin

from ..model.robot_model import RobotModel


def gravity_function(robot: RobotModel) -> Callable[[np.ndarray], np.ndarray]:
    """A fast ``q_rad -> g(q)`` (N m) for ``robot``; not thread-safe (one per thread)."""
    model = robot.model
    data = model.createData()

    def gravity_nm(q_rad: np.ndarray) -> np.ndarray:
        # pinocchio returns a new array on every call (no copy needed: this runs in the FRI reply path)
        return pin.computeGeneralizedGravity(model, data, np.asarray(q_rad, dtype=float))

    return gravity_nm


def gravity_configuration_error(remove_gravity: bool, controller_compensates_gravity: bool) -> str:
    """'' when exactly one side handles gravity for an FRI TORQUE-mode robot, else the problem.

    The robot adds g(q) itself (docs/fri_protocol.md §7). The controller's command includes g(q)
    when it compensates gravity; the bridge subtracts g(q) when ``remove_gravity``.
    Both or neither leave the arm with exactly one g(q); the other two
    combinations compensate gravity twice or not at all.
    """
    if remove_gravity and not controller_compensates_gravity:
        return ("remove_gravity=true but the controller's compensate_gravity=false: "
                "g(q) would be subtracted from a command that does not contain it "
                "(gravity compensated not at all)")
    if not remove_gravity and controller_compensates_gravity:
        return ("remove_gravity=false but the controller's compensate_gravity=true: the "
                "controller's g(q) would be added to the robot's own (gravity compensated twice)")
    return ""
