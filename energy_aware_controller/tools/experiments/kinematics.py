"""World positions of the controller's constrained points from joint positions.

Uses the controller's own pinocchio model and point definitions (link + offset), so
the figures show exactly the points the walls act on.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ...config.controller_config import ControllerConfig
from ...model.robot_model import RobotModel
from ...description import resolve_urdf


class PointKinematics:
    """Forward kinematics of the constrained points of a :class:`ControllerConfig`."""

    def __init__(self, config: ControllerConfig):
        self.robot = RobotModel.from_urdf(resolve_urdf(config.robot_description_file), config.locked_joints)
        self._data = self.robot.model.createData()
        self.points = {pt.name: pt for pt in config.points}
        self._frame_ids = {pt.name: self.robot.frame_id(pt.link) for pt in config.points}
        self._base_id = self.robot.frame_id(config.base_frame)

    def positions_m(self, q_rad: np.ndarray, names) -> np.ndarray:
        """(N, len(names), 3) positions in the base frame for q of shape (N, n_joints)."""
        q_rad = np.atleast_2d(np.asarray(q_rad, dtype=float))
        model, data = self.robot.model, self._data
        out = np.zeros((q_rad.shape[0], len(names), 3))
        for i, q in enumerate(q_rad):
            pin.framesForwardKinematics(model, data, q)
            base = data.oMf[self._base_id]
            for k, name in enumerate(names):
                frame = data.oMf[self._frame_ids[name]]
                world = frame.translation + frame.rotation @ self.points[name].offset_in_link_m
                out[i, k] = base.rotation.T @ (world - base.translation)
        return out
