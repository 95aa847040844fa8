"""World poses of the frames one tick reads, from q, in one compiled call.

The same placements pinocchio's ``forwardKinematics`` + ``updateFramePlacements``
compute (``data.oMi``, ``data.oMf``), for a chain of one-degree-of-freedom joints:

    oMi[j] = oMi[parent(j)] · jointPlacement[j] · X_j(q_j)       (oMi[0] = identity)
    oMf    = oMi[parentJoint(f)] · placement(f)

with X_j a rotation by q_j about the joint's axis (revolute) or a translation by q_j
along it (prismatic), the axis read from pinocchio's motion subspace S_j. Reading the
poses out of pinocchio through Python builds a new SE3 object and array per frame,
which together cost more than pinocchio takes for the whole dynamics; here all of
them cost about as much as one.

Models with any other joint (continuous joints, which pinocchio represents by
cos/sin, floating or spherical joints) are not compiled: ``FramePlacements.compiled``
is False and the tick runs on pinocchio's kinematics and dynamics instead
(``tick_kernel.pinocchio_controller_tick``).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..control.jit import kernel

REVOLUTE = 0
PRISMATIC = 1
_REVOLUTE_TYPES = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
_PRISMATIC_TYPES = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


@kernel
def compose_transforms(a, b, out):
    """out = a · b for homogeneous 4×4 transforms (out may not alias a or b)."""
    for r in range(3):
        for c in range(3):
            out[r, c] = a[r, 0] * b[0, c] + a[r, 1] * b[1, c] + a[r, 2] * b[2, c]
        out[r, 3] = a[r, 0] * b[0, 3] + a[r, 1] * b[1, 3] + a[r, 2] * b[2, 3] + a[r, 3]
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@kernel
def joint_motion(kind, axis, value, out):
    """X_j(q_j): Rodrigues' rotation by ``value`` about the unit ``axis``, or a translation."""
    for r in range(4):
        for c in range(4):
            out[r, c] = 1.0 if r == c else 0.0
    if kind == REVOLUTE:
        s, c = np.sin(value), np.cos(value)
        v = 1.0 - c
        x, y, z = axis[0], axis[1], axis[2]
        out[0, 0] = c + x * x * v
        out[0, 1] = x * y * v - z * s
        out[0, 2] = x * z * v + y * s
        out[1, 0] = y * x * v + z * s
        out[1, 1] = c + y * y * v
        out[1, 2] = y * z * v - x * s
        out[2, 0] = z * x * v - y * s
        out[2, 1] = z * y * v + x * s
        out[2, 2] = c + z * z * v
    else:
        out[0, 3] = axis[0] * value
        out[1, 3] = axis[1] * value
        out[2, 3] = axis[2] * value


@kernel
def frame_placements(q, parents, kinds, axes, q_index, joint_placements, frame_joints, frame_placements_in_joint,
                     joints_out, frames_out):
    """Fill ``frames_out[k]`` with oMf of the k-th frame (eq. in the module docstring).

    ``joints_out`` (njoints × 4 × 4) is scratch for oMi; joint 0 is the universe.
    """
    motion = np.empty((4, 4))
    local = np.empty((4, 4))
    for r in range(4):
        for c in range(4):
            joints_out[0, r, c] = 1.0 if r == c else 0.0
    for j in range(1, parents.shape[0]):
        joint_motion(kinds[j], axes[j], q[q_index[j]], motion)
        compose_transforms(joint_placements[j], motion, local)
        compose_transforms(joints_out[parents[j]], local, joints_out[j])
    frames_from_joints(joints_out, frame_joints, frame_placements_in_joint, frames_out)


@kernel
def frames_from_joints(joints, frame_joints, frame_placements_in_joint, frames_out):
    """``frames_out[k]`` = oMi[parentJoint(k)] · placement(k), from the joints' oMi."""
    for k in range(frame_joints.shape[0]):
        compose_transforms(joints[frame_joints[k]], frame_placements_in_joint[k], frames_out[k])


class FramePlacements:
    """The constant tables of :func:`frame_placements` for ``frame_ids`` of ``model``."""

    def __init__(self, model: pin.Model, frame_ids):
        self.frame_ids = [int(f) for f in frame_ids]
        n = model.njoints
        self.parents = np.array([max(p, 0) for p in model.parents], dtype=np.int64)
        self.kinds = np.zeros(n, dtype=np.int64)
        self.axes = np.zeros((n, 3))
        self.q_index = np.zeros(n, dtype=np.int64)
        self.joint_placements = np.empty((n, 4, 4))
        self.joint_placements[0] = np.eye(4)
        self.compiled = True
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))  # fills S, constant for these joints
        for j in range(1, n):
            joint = model.joints[j]
            kind = joint.shortname()
            if kind in _REVOLUTE_TYPES:
                self.kinds[j], axis = REVOLUTE, np.asarray(data.joints[j].S).reshape(6)[3:]
            elif kind in _PRISMATIC_TYPES:
                self.kinds[j], axis = PRISMATIC, np.asarray(data.joints[j].S).reshape(6)[:3]
            else:
                self.compiled = False
                break
            self.axes[j] = axis / np.linalg.norm(axis)
            self.q_index[j] = joint.idx_q
            self.joint_placements[j] = model.jointPlacements[j].homogeneous
        self.frame_joints = np.array([model.frames[f].parentJoint for f in self.frame_ids], dtype=np.int64)
        self.frame_placements_in_joint = np.array([model.frames[f].placement.homogeneous for f in self.frame_ids],
                                                  dtype=float).reshape(len(self.frame_ids), 4, 4)
        self._joints = np.empty((n, 4, 4))

    def compute(self, q_rad: np.ndarray, frames_out: np.ndarray) -> None:
        """``frames_out[k]`` = world pose of ``frame_ids[k]`` at ``q_rad`` (compiled models only)."""
        frame_placements(q_rad, self.parents, self.kinds, self.axes, self.q_index, self.joint_placements,
                         self.frame_joints, self.frame_placements_in_joint, self._joints, frames_out)
