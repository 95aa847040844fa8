"""Kinematics and dynamics of one control tick, computed once and read by every term.

``pinocchio.computeAllTerms`` gives M(q) (both triangles), C(q, q̇) q̇ + g(q) and
every joint Jacobian in the world frame (``data.J``: column j is joint j's motion
in world coordinates, linear part at the world origin); ``computeGeneralizedGravity``
adds g(q) and ``updateFramePlacements`` the frames' poses.

A wrench (f, m) on a point p of a link maps to joint torques through the transpose
of that point's Jacobian, ``τ = J_v(p)ᵀ f + J_ωᵀ m`` with ``J_v(p) = J_v − p̂ J_ω``
over the joints that move the link (equivalent to eqs. 8–9 and 21–22 with the
adjoint to frame 0 and the spatial Jacobian).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..control.jit import inlined_kernel, kernel


def support_mask(model: pin.Model, frame_id: int) -> np.ndarray:
    """1.0 in the columns of the joints that move ``frame_id`` (its parent's supports)."""
    mask = np.zeros(model.nv)
    for joint in model.supports[model.frames[frame_id].parentJoint]:
        if joint > 0:
            start = model.idx_vs[joint]
            mask[start:start + model.nvs[joint]] = 1.0
    return mask


@inlined_kernel
def point_jacobian_column(jacobian_world, j, point_world_m):
    """Column j of the point p's Jacobian, ``(J_v(p)_j, J_ω,j)`` as six floats: the linear
    part ``v_j − p × ω_j`` (``v_j`` is the velocity of the point at the world origin)."""
    w0, w1, w2 = jacobian_world[3, j], jacobian_world[4, j], jacobian_world[5, j]
    v0 = jacobian_world[0, j] - (point_world_m[1] * w2 - point_world_m[2] * w1)
    v1 = jacobian_world[1, j] - (point_world_m[2] * w0 - point_world_m[0] * w2)
    v2 = jacobian_world[2, j] - (point_world_m[0] * w1 - point_world_m[1] * w0)
    return v0, v1, v2, w0, w1, w2


@kernel
def add_wrench_torque(jacobian_world, support, point_world_m, force_world_n, moment_world_nm, torque_out):
    """``torque_out += J_v(p)ᵀ f + J_ωᵀ m`` for a wrench in world axes on the point p
    (moment about p), over the joints in ``support``."""
    for j in range(jacobian_world.shape[1]):
        if support[j] == 0.0:
            continue
        v0, v1, v2, w0, w1, w2 = point_jacobian_column(jacobian_world, j, point_world_m)
        torque_out[j] += (v0 * force_world_n[0] + v1 * force_world_n[1] + v2 * force_world_n[2]
                          + w0 * moment_world_nm[0] + w1 * moment_world_nm[1] + w2 * moment_world_nm[2])


@kernel
def directional_jacobian_row(jacobian_world, support, point_world_m, direction_world, row_out):
    """``row_out = nᵀ J_v(p)``: the rate of the point's motion along n per joint velocity."""
    for j in range(jacobian_world.shape[1]):
        if support[j] == 0.0:
            row_out[j] = 0.0
            continue
        v0, v1, v2 = point_jacobian_column(jacobian_world, j, point_world_m)[:3]
        row_out[j] = v0 * direction_world[0] + v1 * direction_world[1] + v2 * direction_world[2]


class RobotState:
    """One tick's q, q̇ and the pinocchio quantities derived from them (the controller's
    ``dynamics="pinocchio"`` path; :mod:`.chain_dynamics` computes the same in the
    compiled tick).

    The arrays are views of the pinocchio data: valid until its next tick (the
    controller's kernel consumes them at once). ``frames`` holds the homogeneous
    world poses of ``frame_ids``, in that order.
    """

    __slots__ = ("q_rad", "dq_rad_per_s", "mass_matrix", "jacobian_world", "nonlinear_nm", "gravity_nm", "frames")

    def __init__(self, model: pin.Model, data: pin.Data, q_rad: np.ndarray, dq_rad_per_s: np.ndarray,
                 frame_ids=(), frames_out: np.ndarray | None = None):
        self.q_rad = q_rad
        self.dq_rad_per_s = dq_rad_per_s
        pin.computeAllTerms(model, data, q_rad, dq_rad_per_s)
        self.gravity_nm = pin.computeGeneralizedGravity(model, data, q_rad)
        self.mass_matrix = data.M
        self.jacobian_world = data.J
        self.nonlinear_nm = data.nle
        frames = np.empty((len(frame_ids), 4, 4)) if frames_out is None else frames_out
        pin.updateFramePlacements(model, data)
        oMf = data.oMf
        for k, frame_id in enumerate(frame_ids):
            frames[k] = oMf[frame_id].homogeneous
        self.frames = frames
