"""g(q) with one pinocchio ``Data`` kept between calls (the FRI loops call it every cycle)."""
from __future__ import annotations

from typing import Callable

import numpy as np
import pinocchio as pin

from ..core.robot_model import RobotModel


def gravity_function(robot: RobotModel) -> Callable[[np.ndarray], np.ndarray]:
    """A fast ``q_rad -> g(q)`` (N m) for ``robot``; not thread-safe (one per thread)."""
    model = robot.model
    data = model.createData()

    def gravity_nm(q_rad: np.ndarray) -> np.ndarray:
        return np.array(pin.computeGeneralizedGravity(model, data, np.asarray(q_rad, dtype=float)))

    return gravity_nm
