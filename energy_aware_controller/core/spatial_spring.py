"""The motion-generating spatial spring with co-stiffness (paper eqs. 4–7, 11).

Frames: 7 is the end-effector (flange) frame, d the desired frame. With
``H^d_7 = (H^0_d)⁻¹ H^0_7``, ``R = R^d_7`` and ``p = p^d_7``:

* co-stiffness (7): ``G = ½ tr(K) I₃ − K`` for K_t, K_r, K_c;
* body wrench on frame 7, expressed in frame 7, moment about its origin (5)–(6)::

      f̂ = −Rᵀ as(G_t p̂) R − as(G_t Rᵀ p̂ R) − 2 as(G_c R)
      m̂ = −2 as(G_r R) − as(G_t Rᵀ p̂ p̂ R) − 2 as(G_c p̂ R)

* potential energy (11), with the constant that makes it zero at the goal
  (DESIGN §3)::

      U = tr(G_r) − tr(G_r R) − ¼ tr(p̂ G_t p̂) − ¼ tr(p̂ R G_t Rᵀ p̂) + tr(G_c Rᵀ p̂)

The wrench is minus the gradient of U: ``J_bodyᵀ (f, m) = −∂U/∂q`` for any
configuration (tested by finite differences).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError
from .so3 import skew


def co_stiffness(stiffness: np.ndarray) -> np.ndarray:
    """G = ½ tr(K) I₃ − K (eq. 7)."""
    return 0.5 * np.trace(stiffness) * np.eye(3) - stiffness


def _as_matrix3(value, name: str) -> np.ndarray:
    m = np.asarray(value, dtype=float)
    if m.shape == (9,):
        m = m.reshape(3, 3)
    if m.shape != (3, 3):
        raise ConfigError(f"{name} must be a 3x3 matrix (or 9 row-major values), got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ConfigError(f"{name} must be finite, got {m.tolist()}")
    return m


def validated_stiffness(value, name: str, positive_definite: bool) -> np.ndarray:
    """A 3×3 stiffness: symmetric and (optionally) positive definite.

    Raises:
        ConfigError: naming ``name`` and the offending matrix or eigenvalue.
    """
    m = _as_matrix3(value, name)
    if not np.allclose(m, m.T, rtol=1e-9, atol=1e-9 * max(1.0, float(np.abs(m).max()))):
        raise ConfigError(f"{name} must be symmetric, got {m.tolist()}")
    if positive_definite:
        smallest = float(np.linalg.eigvalsh(0.5 * (m + m.T)).min())
        if smallest <= 0.0:
            raise ConfigError(f"{name} must be positive definite; smallest eigenvalue {smallest:.6g} "
                              f"of {m.tolist()}")
    return m


@dataclass(frozen=True)
class SpatialStiffness:
    """K_t (N/m), K_r (N m/rad), K_c (N/rad) of eq. (4); validated on construction."""

    translational_n_per_m: np.ndarray
    rotational_nm_per_rad: np.ndarray
    coupling_n_per_rad: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "translational_n_per_m", validated_stiffness(
            self.translational_n_per_m, "translational stiffness K_t", positive_definite=True))
        object.__setattr__(self, "rotational_nm_per_rad", validated_stiffness(
            self.rotational_nm_per_rad, "rotational stiffness K_r", positive_definite=True))
        object.__setattr__(self, "coupling_n_per_rad", validated_stiffness(
            self.coupling_n_per_rad, "coupling stiffness K_c", positive_definite=False))

    def co_stiffnesses(self) -> "CoStiffness":
        return CoStiffness(co_stiffness(self.translational_n_per_m),
                           co_stiffness(self.rotational_nm_per_rad),
                           co_stiffness(self.coupling_n_per_rad))


@dataclass(frozen=True)
class CoStiffness:
    """G_t, G_r, G_c of eq. (7); ``scaled(λ)`` is eq. (12).

    ``has_coupling`` is False when G_c = 0 (the coupling terms are then skipped).
    """

    translational: np.ndarray
    rotational: np.ndarray
    coupling: np.ndarray
    translational_stiffness: np.ndarray = field(init=False, repr=False)
    has_coupling: bool = field(init=False, repr=False)
    _lists: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # K_t recovered from G_t: tr(G) I − G = K (since tr G = ½ tr K)
        k_t = np.trace(self.translational) * np.eye(3) - self.translational
        object.__setattr__(self, "translational_stiffness", k_t)
        object.__setattr__(self, "has_coupling", bool(np.any(self.coupling)))
        object.__setattr__(self, "_lists", (k_t.tolist(), self.translational.tolist(),
                                            self.rotational.tolist(), float(np.trace(self.translational)),
                                            float(np.trace(self.rotational))))

    def scaled(self, factor: float) -> "CoStiffness":
        return CoStiffness(factor * self.translational, factor * self.rotational, factor * self.coupling)


# The hot path works on Python floats: for 3-vectors a Python expression is ~3x
# faster than a numpy call. The matrix forms of eqs. (5), (6), (11) are kept in the
# test suite as the reference these are checked against.

def _mat_vec(a, x):
    return (a[0][0] * x[0] + a[0][1] * x[1] + a[0][2] * x[2],
            a[1][0] * x[0] + a[1][1] * x[1] + a[1][2] * x[2],
            a[2][0] * x[0] + a[2][1] * x[1] + a[2][2] * x[2])


def _mat_t_vec(a, x):
    return (a[0][0] * x[0] + a[1][0] * x[1] + a[2][0] * x[2],
            a[0][1] * x[0] + a[1][1] * x[1] + a[2][1] * x[2],
            a[0][2] * x[0] + a[1][2] * x[1] + a[2][2] * x[2])


def _translational_terms(k_t, g_t, r, p, factor: float):
    """Shared by eqs. (5)–(6) and (17)–(18): (force, moment, rt_p, g_t rt_p) as tuples.

    Identities for symmetric S: ``as(S x̂) = ½ ((tr S) I − S) x ^`` and
    ``tr(G) I − G = K``, so ``−Rᵀ as(G_t p̂) R − as(G_t Rᵀ p̂ R) = −½ (Rᵀ K_t p + K_t Rᵀ p)^``;
    with ``r = Rᵀp``, ``as(G_t Rᵀ p̂ p̂ R) = ½ (r × G_t r)^``.
    """
    rt_p = _mat_t_vec(r, p)
    rt_kp = _mat_t_vec(r, _mat_vec(k_t, p))
    k_rtp = _mat_vec(k_t, rt_p)
    g_rtp = _mat_vec(g_t, rt_p)
    h = -0.5 * factor
    force = (h * (rt_kp[0] + k_rtp[0]), h * (rt_kp[1] + k_rtp[1]), h * (rt_kp[2] + k_rtp[2]))
    moment = (h * (rt_p[1] * g_rtp[2] - rt_p[2] * g_rtp[1]),
              h * (rt_p[2] * g_rtp[0] - rt_p[0] * g_rtp[2]),
              h * (rt_p[0] * g_rtp[1] - rt_p[1] * g_rtp[0]))
    return force, moment, rt_p, g_rtp


def translational_spring_wrench(k_t: np.ndarray, g_t: np.ndarray, rotation: np.ndarray,
                                position_m: np.ndarray, factor: float = 1.0) -> np.ndarray:
    """The K_t/G_t part of eqs. (5)–(6), i.e. all of eqs. (17)–(18): body wrench (f, m)
    of the spring ``factor · K_t`` (the wall fields pass σ as the factor, eq. 20).

    ``f = −½ (Rᵀ K_t p + K_t Rᵀ p)``, ``m = −½ (Rᵀp) × (G_t Rᵀp)``.
    """
    force, moment, _, _ = _translational_terms(k_t.tolist(), g_t.tolist(), rotation.tolist(),
                                               position_m.tolist(), factor)
    return np.array(force + moment)


def spring_energy_and_wrench(g: CoStiffness, rotation_ee_in_desired: np.ndarray,
                             position_ee_in_desired_m: np.ndarray) -> tuple[float, np.ndarray]:
    """(U of eq. 11 — zero at the goal, DESIGN §3 —, body wrench (f, m) of eqs. 5–6).

    ``rotation_ee_in_desired`` = R^d_7, ``position_ee_in_desired_m`` = p^d_7; the wrench
    acts on frame 7, is expressed in frame 7, moment about its origin [N, N m].
    U uses ``tr(p̂ S p̂) = pᵀ S p − |p|² tr S``.
    """
    k_t, g_t, g_r, trace_gt, trace_gr = g._lists
    r = rotation_ee_in_desired.tolist()
    p = position_ee_in_desired_m.tolist()
    force, moment, rt_p, g_rtp = _translational_terms(k_t, g_t, r, p, 1.0)
    # G_r R and the vector of its antisymmetric part (the rotational spring, eq. 6)
    gr = [[g_r[i][0] * r[0][j] + g_r[i][1] * r[1][j] + g_r[i][2] * r[2][j] for j in range(3)] for i in range(3)]
    moment = (moment[0] - (gr[2][1] - gr[1][2]), moment[1] - (gr[0][2] - gr[2][0]),
              moment[2] - (gr[1][0] - gr[0][1]))
    p_sq = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
    g_p = _mat_vec(g_t, p)
    p_gt_p = p[0] * g_p[0] + p[1] * g_p[1] + p[2] * g_p[2]
    rtp_gt_rtp = rt_p[0] * g_rtp[0] + rt_p[1] * g_rtp[1] + rt_p[2] * g_rtp[2]
    energy = (trace_gr - (gr[0][0] + gr[1][1] + gr[2][2])
              - 0.25 * (p_gt_p - p_sq * trace_gt) - 0.25 * (rtp_gt_rtp - p_sq * trace_gt))
    wrench = np.array(force + moment)
    if g.has_coupling:
        rotation = rotation_ee_in_desired
        p_hat = skew(position_ee_in_desired_m)
        wrench[:3] -= 2.0 * _vee_antisymmetric(g.coupling @ rotation)
        wrench[3:] -= 2.0 * _vee_antisymmetric(g.coupling @ p_hat @ rotation)
        energy += float(np.trace(g.coupling @ rotation.T @ p_hat))
    return float(energy), wrench


def _vee_antisymmetric(a: np.ndarray) -> np.ndarray:
    """The vector of as(A) = (A − Aᵀ)/2."""
    return 0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


def spring_wrench_in_ee(g: CoStiffness, rotation_ee_in_desired: np.ndarray,
                        position_ee_in_desired_m: np.ndarray) -> np.ndarray:
    """Body wrench (f, m) on frame 7 in frame 7 (eqs. 5–6), 6-vector [N, N m]."""
    return spring_energy_and_wrench(g, rotation_ee_in_desired, position_ee_in_desired_m)[1]


def spring_energy_j(g: CoStiffness, rotation_ee_in_desired: np.ndarray,
                    position_ee_in_desired_m: np.ndarray) -> float:
    """U of eq. (11) with the constant tr(G_r) that makes U = 0 at the goal (DESIGN §3)."""
    return spring_energy_and_wrench(g, rotation_ee_in_desired, position_ee_in_desired_m)[0]
