"""Small SO(3) helpers: skew matrices, antisymmetric parts, quaternions."""
from __future__ import annotations

import numpy as np

from .errors import InputError


def skew(v: np.ndarray) -> np.ndarray:
    """x̂: the skew-symmetric matrix with x̂ y = x × y."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ~25x more for a single pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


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
    trace = float(np.trace(r))
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + r[i, i] - r[j, j] - r[k, k], 1e-300))
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    q /= np.linalg.norm(q)
    return q if q[3] >= 0.0 else -q
