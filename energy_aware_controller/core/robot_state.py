"""Kinematics and dynamics of one control tick, computed once and read by every term.

``pinocchio.computeAllTerms`` gives M(q) (both triangles), C(q, q̇) q̇ + g(q), the
body velocities, every joint Jacobian and placement; frame placements and g(q) are
added. Jacobians are body (pinocchio LOCAL) Jacobians: the wrench of a term on
frame i, expressed in frame i, maps to joint torques as ``J_bodyᵀ w`` (equivalent
to eqs. 8–9 and 21–22 with the adjoint to frame 0 and the spatial Jacobian).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from .so3 import skew


class RobotState:
    """One tick's q, q̇ and everything derived from them.

    Arrays handed out are copies owned by the state (the pinocchio data is reused
    by the next tick).
    """

    __slots__ = ("_model", "_data", "q_rad", "dq_rad_per_s", "gravity_nm", "coriolis_nm",
                 "kinetic_energy_j", "_inverse_mass")

    def __init__(self, model: pin.Model, data: pin.Data, q_rad: np.ndarray, dq_rad_per_s: np.ndarray):
        self._model = model
        self._data = data
        self.q_rad = q_rad
        self.dq_rad_per_s = dq_rad_per_s
        pin.computeAllTerms(model, data, q_rad, dq_rad_per_s)
        pin.updateFramePlacements(model, data)
        # T = ½ q̇ᵀ M(q) q̇ from the body velocities computeAllTerms just computed
        self.kinetic_energy_j = float(pin.computeKineticEnergy(model, data))
        nonlinear = data.nle.copy()
        self.gravity_nm = pin.computeGeneralizedGravity(model, data, q_rad).copy()
        self.coriolis_nm = nonlinear - self.gravity_nm
        self._inverse_mass = None

    @property
    def mass_diagonal(self) -> np.ndarray:
        """diag M(q)."""
        return self._data.M.diagonal().copy()

    @property
    def inverse_mass_matrix(self) -> np.ndarray:
        """M(q)⁻¹ (computed on first use: only active wall fields need it)."""
        if self._inverse_mass is None:
            upper = pin.computeMinverse(self._model, self._data, self.q_rad)
            self._inverse_mass = np.triu(upper) + np.triu(upper, 1).T
        return self._inverse_mass

    @property
    def mass_matrix(self) -> np.ndarray:
        """M(q) (a copy)."""
        return self._data.M.copy()

    def frame_translation(self, frame_id: int) -> np.ndarray:
        """p^0_i of a frame."""
        return self._data.oMf[frame_id].translation

    def frame_rotation(self, frame_id: int) -> np.ndarray:
        """R^0_i of a frame."""
        return self._data.oMf[frame_id].rotation

    def frame_jacobian_in_frame(self, frame_id: int) -> np.ndarray:
        """6×n body Jacobian of a frame (linear rows first), expressed in that frame."""
        return pin.getFrameJacobian(self._model, self._data, frame_id, pin.LOCAL)

    def point_jacobian_in_link(self, frame_id: int, offset_in_link_m: np.ndarray) -> np.ndarray:
        """Body Jacobian of a frame translated by ``offset_in_link_m`` from the link frame
        (same orientation as the link): linear rows ``J_v − r̂ J_ω``."""
        jacobian = self.frame_jacobian_in_frame(frame_id)
        if offset_in_link_m.any():
            jacobian[:3] -= skew(offset_in_link_m) @ jacobian[3:]
        return jacobian
