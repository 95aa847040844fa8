"""Small SO(3) helpers: skew matrices, antisymmetric parts, quaternions."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import InputError


def skew(v: np.ndarray) -> np.ndarray:
    """x̂: the skew-symmetric matrix with x̂ y = x × y."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def unskew(m: np.ndarray) -> np.ndarray:
    """The vector of a skew-symmetric matrix (inverse of :func:`skew`)."""
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def antisymmetric_part(a: np.ndarray) -> np.ndarray:
    """as(A) = (A − Aᵀ)/2 (the paper's as() operator, eqs. 5–6)."""
    return 0.5 * (a - a.T)


def quaternion_xyzw_to_matrix(quaternion_xyzw, name: str = "quaternion") -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalised first.

    Raises:
        InputError: not 4 finite numbers, or norm below 1e-6.
    """
    q = np.asarray(quaternion_xyzw, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise InputError(f"{name} must be 4 finite numbers (x, y, z, w), got {quaternion_xyzw!r}")
    norm = float(np.linalg.norm(q))
    if norm < 1e-6:
        raise InputError(f"{name} has zero norm ({norm:.3g}), got {quaternion_xyzw!r}")
    x, y, z, w = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion_xyzw(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w ≥ 0 of a rotation matrix."""
    q = np.asarray(pin.Quaternion(np.asarray(r, dtype=float)).normalized().coeffs()).copy()
    return q if q[3] >= 0.0 else -q
