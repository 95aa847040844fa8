"""Dense linear algebra on small matrices (3×3, n×n with n ≈ 7) inside the kernels.

numba's ``@`` and ``np.linalg`` go through SciPy's BLAS/LAPACK; for matrices this
small explicit loops are as fast and keep the core free of that dependency.
"""
from __future__ import annotations

import numpy as np

from ..control.jit import kernel


@kernel
def mat3_mul(a, b):
    """A B for 3×3 matrices (a new array)."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
    return out


@kernel
def mat3_t_mul(a, b):
    """Aᵀ B for 3×3 matrices (a new array)."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[0, i] * b[0, j] + a[1, i] * b[1, j] + a[2, i] * b[2, j]
    return out


@kernel
def vee_of_antisymmetric_twice(a):
    """2 · vee(as(A)) = (A₂₁ − A₁₂, A₀₂ − A₂₀, A₁₀ − A₀₁)."""
    return a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]


@kernel
def cholesky_lower(matrix):
    """L with L Lᵀ = A for a symmetric positive definite A (only its lower triangle is
    read). Returns (L, ok); ok is False when A is not positive definite."""
    n = matrix.shape[0]
    lower = np.zeros((n, n))
    for j in range(n):
        diagonal = matrix[j, j]
        for k in range(j):
            diagonal -= lower[j, k] * lower[j, k]
        if not diagonal > 0.0:
            return lower, False
        lower[j, j] = np.sqrt(diagonal)
        for i in range(j + 1, n):
            value = matrix[i, j]
            for k in range(j):
                value -= lower[i, k] * lower[j, k]
            lower[i, j] = value / lower[j, j]
    return lower, True


@kernel
def inverse_quadratic_form(lower, vector):
    """vᵀ A⁻¹ v from A's Cholesky factor L: |L⁻¹ v|² (forward substitution)."""
    n = lower.shape[0]
    y = np.empty(n)
    total = 0.0
    for i in range(n):
        value = vector[i]
        for k in range(i):
            value -= lower[i, k] * y[k]
        y[i] = value / lower[i, i]
        total += y[i] * y[i]
    return total
