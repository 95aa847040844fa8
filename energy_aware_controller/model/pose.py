"""A rigid pose (position + rotation) in the base frame, validated."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .so3 import matrix_to_quaternion_xyzw, quaternion_xyzw_to_matrix


@dataclass(frozen=True)
class Pose:
    """``position_m`` and ``rotation`` (3×3, orthonormal) of a frame in the base frame."""

    position_m: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        position = np.asarray(self.position_m, dtype=float)
        rotation = np.asarray(self.rotation, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise InputError(f"pose position must be 3 finite numbers (m), got {self.position_m!r}")
        if rotation.shape != (3, 3) or not np.all(np.isfinite(rotation)):
            raise InputError(f"pose rotation must be a finite 3x3 matrix, got {self.rotation!r}")
        if np.abs(rotation.T @ rotation - np.eye(3)).max() > 1e-6 or np.linalg.det(rotation) < 0.0:
            raise InputError(f"pose rotation is not a rotation matrix: {rotation.tolist()}")
        object.__setattr__(self, "position_m", np.ascontiguousarray(position))
        object.__setattr__(self, "rotation", np.ascontiguousarray(rotation))

    @classmethod
    def trusted(cls, position_m: np.ndarray, rotation: np.ndarray) -> "Pose":
        """Without validation: for poses computed by forward kinematics (hot path)."""
        pose = object.__new__(cls)
        object.__setattr__(pose, "position_m", position_m)
        object.__setattr__(pose, "rotation", rotation)
        return pose

    @classmethod
    def from_position_quaternion(cls, position_m, quaternion_xyzw) -> "Pose":
        """Build from a position and a quaternion (x, y, z, w), normalised here.

        Raises:
            InputError: non-finite values, or a zero quaternion.
        """
        return cls(np.asarray(position_m, dtype=float),
                   quaternion_xyzw_to_matrix(quaternion_xyzw, "goal orientation quaternion"))

    @property
    def kernel_matrix(self) -> np.ndarray:
        """[R | p] (3 × 4, float64, C-contiguous) as the compiled tick reads it, made once."""
        matrix = self.__dict__.get("_kernel_matrix")
        if matrix is None:
            matrix = np.empty((3, 4))
            matrix[:, :3] = self.rotation
            matrix[:, 3] = self.position_m
            object.__setattr__(self, "_kernel_matrix", matrix)
        return matrix

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        return matrix_to_quaternion_xyzw(self.rotation)
