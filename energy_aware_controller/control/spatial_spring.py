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

from ..errors import ConfigError
from .jit import inlined_kernel, kernel
from .loop_stability import SPRING_SHARE
from ..model.robot_state import add_wrench_torque, point_jacobian_column
from ..model.small_linalg import mat3_mul, mat3_t_mul, vee_of_antisymmetric_twice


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
    stack: np.ndarray = field(init=False, repr=False)  # (K_t, G_t, G_r, G_c), 4×3×3, for the kernels

    def __post_init__(self) -> None:
        # K_t recovered from G_t: tr(G) I − G = K (since tr G = ½ tr K)
        k_t = np.trace(self.translational) * np.eye(3) - self.translational
        object.__setattr__(self, "translational_stiffness", k_t)
        object.__setattr__(self, "has_coupling", bool(np.any(self.coupling)))
        stack = np.ascontiguousarray(np.stack((k_t, self.translational, self.rotational, self.coupling)),
                                     dtype=float)
        stack.setflags(write=False)
        object.__setattr__(self, "stack", stack)

    def scaled(self, factor: float) -> "CoStiffness":
        return CoStiffness(factor * self.translational, factor * self.rotational, factor * self.coupling)


# The kernels below are eqs. (5), (6), (11) multiplied out for 3×3 matrices; the
# matrix forms as printed are kept in the test suite as the reference.

@kernel
def translational_spring_body_wrench(k_t, g_t, rotation, position_m, factor, wrench_out):
    """The K_t/G_t part of eqs. (5)–(6), i.e. all of eqs. (17)–(18), *added* to
    ``wrench_out`` (6: force then moment): the body wrench of the spring ``factor · K_t``.

    With r = Rᵀp and the identities, for symmetric S, ``as(S x̂) = ½ ((tr S) I − S) x ^``
    and ``tr(G) I − G = K``::

        f = −½ (Rᵀ K_t p + K_t r),     m = −½ r × (G_t r)

    Returns (r, G_t r) for the energy of eq. (11).
    """
    r0 = rotation[0, 0] * position_m[0] + rotation[1, 0] * position_m[1] + rotation[2, 0] * position_m[2]
    r1 = rotation[0, 1] * position_m[0] + rotation[1, 1] * position_m[1] + rotation[2, 1] * position_m[2]
    r2 = rotation[0, 2] * position_m[0] + rotation[1, 2] * position_m[1] + rotation[2, 2] * position_m[2]
    h = -0.5 * factor
    k_p = np.empty(3)
    for i in range(3):
        k_p[i] = k_t[i, 0] * position_m[0] + k_t[i, 1] * position_m[1] + k_t[i, 2] * position_m[2]
    g_r = np.empty(3)
    for i in range(3):
        g_r[i] = g_t[i, 0] * r0 + g_t[i, 1] * r1 + g_t[i, 2] * r2
        rt_kp = rotation[0, i] * k_p[0] + rotation[1, i] * k_p[1] + rotation[2, i] * k_p[2]
        k_r = k_t[i, 0] * r0 + k_t[i, 1] * r1 + k_t[i, 2] * r2
        wrench_out[i] += h * (rt_kp + k_r)
    wrench_out[3] += h * (r1 * g_r[2] - r2 * g_r[1])
    wrench_out[4] += h * (r2 * g_r[0] - r0 * g_r[2])
    wrench_out[5] += h * (r0 * g_r[1] - r1 * g_r[0])
    return r0, r1, r2, g_r[0], g_r[1], g_r[2]


@kernel
def spring_energy_and_body_wrench(co_stiffness_stack, has_coupling, rotation, position_m, scale, wrench_out):
    """U of eq. (11) — zero at the goal, DESIGN §3 — returned, and the body wrench (f, m)
    of eqs. (5)–(6) written to ``wrench_out``, for the co-stiffnesses ``scale · G``.

    ``co_stiffness_stack`` is (K_t, G_t, G_r, G_c) as a 4×3×3 array; ``rotation`` = R^d_7,
    ``position_m`` = p^d_7. The wrench acts on frame 7, is expressed in frame 7, moment
    about its origin [N, N m]. Every term is linear in G, so ``scale`` multiplies the
    results. U uses ``tr(p̂ S p̂) = pᵀ S p − |p|² tr S``.
    """
    k_t = co_stiffness_stack[0]
    g_t = co_stiffness_stack[1]
    g_rot = co_stiffness_stack[2]
    g_c = co_stiffness_stack[3]
    for i in range(6):
        wrench_out[i] = 0.0
    r0, r1, r2, gr0, gr1, gr2 = translational_spring_body_wrench(k_t, g_t, rotation, position_m, 1.0, wrench_out)
    # G_r R: the rotational spring's moment is minus twice the vector of its antisymmetric part
    a = mat3_mul(g_rot, rotation)
    m0, m1, m2 = vee_of_antisymmetric_twice(a)
    wrench_out[3] -= m0
    wrench_out[4] -= m1
    wrench_out[5] -= m2
    p0, p1, p2 = position_m[0], position_m[1], position_m[2]
    p_sq = p0 * p0 + p1 * p1 + p2 * p2
    trace_gt = g_t[0, 0] + g_t[1, 1] + g_t[2, 2]
    p_gt_p = 0.0
    for i in range(3):
        p_gt_p += position_m[i] * (g_t[i, 0] * p0 + g_t[i, 1] * p1 + g_t[i, 2] * p2)
    r_gt_r = r0 * gr0 + r1 * gr1 + r2 * gr2
    energy = ((g_rot[0, 0] + g_rot[1, 1] + g_rot[2, 2]) - (a[0, 0] + a[1, 1] + a[2, 2])
              - 0.25 * (p_gt_p - p_sq * trace_gt) - 0.25 * (r_gt_r - p_sq * trace_gt))
    if has_coupling:
        f0, f1, f2 = vee_of_antisymmetric_twice(mat3_mul(g_c, rotation))
        wrench_out[0] -= f0
        wrench_out[1] -= f1
        wrench_out[2] -= f2
        p_hat = np.array([[0.0, -p2, p1], [p2, 0.0, -p0], [-p1, p0, 0.0]])
        m0, m1, m2 = vee_of_antisymmetric_twice(mat3_mul(mat3_mul(g_c, p_hat), rotation))
        wrench_out[3] -= m0
        wrench_out[4] -= m1
        wrench_out[5] -= m2
        c = mat3_mul(g_c, mat3_t_mul(rotation, p_hat))
        energy += c[0, 0] + c[1, 1] + c[2, 2]
    for i in range(6):
        wrench_out[i] *= scale
    return scale * energy


@inlined_kernel
def spring_stiffness_cap(jacobian_world, ee_support, ee_frame_world, stiffness_scale, settings, budget):
    """Cap 3 of :mod:`.loop_stability`: the spring's joint stiffness within
    ``SPRING_SHARE`` of each joint's stiffness budget, one scale for the whole spring.

    Joint i feels at most ``s (λ_max(K_t) |J_v,i|² + λ_max(K_r) |J_ω,i|² + 2 σ_max(K_c)
    |J_v,i| |J_ω,i|)`` at the flange (``ee_frame_world``, 4 × 4), s = ``stiffness_scale``.
    Returns the scale (1 when the caps are off) and writes the spring's normalised joint
    stiffness after it to ``budget.spring_kappa`` (``budget`` a
    :class:`.loop_stability.JointBudget`, ``settings`` a :class:`.tick_inputs.TickSettings`)."""
    if not budget.capped:
        return 1.0
    n = ee_support.shape[0]
    period = budget.period_s
    kappa_out = budget.spring_kappa
    scale = 1.0
    ee_point = ee_frame_world[:3, 3]
    for i in range(n):
        if ee_support[i] == 0.0:
            continue
        v0, v1, v2, w0, w1, w2 = point_jacobian_column(jacobian_world, i, ee_point)
        linear, angular = v0 * v0 + v1 * v1 + v2 * v2, w0 * w0 + w1 * w1 + w2 * w2
        joint_stiffness = stiffness_scale * (settings.spring_translational_max_n_per_m * linear
                                             + settings.spring_rotational_max_nm_per_rad * angular
                                             + 2.0 * settings.spring_coupling_max_n_per_rad * np.sqrt(linear * angular))
        kappa = joint_stiffness * period * period / budget.inertia[i]
        kappa_out[i] = kappa
        if kappa > 0.0:
            scale = min(scale, SPRING_SHARE * budget.stiffness_budget[i] / kappa)
    for i in range(n):
        kappa_out[i] *= scale
    return scale


@inlined_kernel
def pose_in_base(frame_world, base_world, base_is_world):
    """[R | p] (3 × 4) of a frame in the base frame, from both frames' world poses (4 × 4)."""
    rotation_world = frame_world[:3, :3]
    position_world = frame_world[:3, 3]
    pose = np.empty((3, 4))
    if base_is_world:
        pose[:, :3] = rotation_world
        pose[:, 3] = position_world
        return pose
    for i in range(3):
        for j in range(3):
            pose[i, j] = base_world[0, i] * rotation_world[0, j] + base_world[1, i] * rotation_world[1, j] \
                + base_world[2, i] * rotation_world[2, j]
        pose[i, 3] = base_world[0, i] * (position_world[0] - base_world[0, 3]) + base_world[1, i] * (position_world[1]
                                                                                               - base_world[1, 3]) \
            + base_world[2, i] * (position_world[2] - base_world[2, 3])
    return pose


@inlined_kernel
def spring_to_goal(ee_in_base, goal_in_base, co_stiffness_stack, has_coupling, scale, wrench_out):
    """U of eq. (11) (≥ 0) for the flange at ``ee_in_base`` and the goal ``goal_in_base``
    (both [R | p], 3 × 4, in the base frame), and the body wrench of eqs. (5)–(6) on the
    flange in ``wrench_out``, for the co-stiffnesses ``scale · G``:
    H^d_7 = (H^0_d)⁻¹ H^0_7, then :func:`spring_energy_and_body_wrench`."""
    rotation_ee_in_desired = np.empty((3, 3))
    position_ee_in_desired = np.empty(3)
    for i in range(3):
        for j in range(3):
            rotation_ee_in_desired[i, j] = goal_in_base[0, i] * ee_in_base[0, j] \
                + goal_in_base[1, i] * ee_in_base[1, j] + goal_in_base[2, i] * ee_in_base[2, j]
        position_ee_in_desired[i] = goal_in_base[0, i] * (ee_in_base[0, 3] - goal_in_base[0, 3]) \
            + goal_in_base[1, i] * (ee_in_base[1, 3] - goal_in_base[1, 3]) \
            + goal_in_base[2, i] * (ee_in_base[2, 3] - goal_in_base[2, 3])
    spring = spring_energy_and_body_wrench(co_stiffness_stack, has_coupling, rotation_ee_in_desired,
                                           position_ee_in_desired, scale, wrench_out)
    return max(spring, 0.0)  # ≥ 0 analytically; clip round-off at the goal


@inlined_kernel
def add_spring_torque(jacobian_world, ee_support, ee_frame_world, lam, wrench, torque_out):
    """τ_Motion of eqs. (8)–(9) *added* to ``torque_out``: the flange's body ``wrench``
    (force, moment) scaled by λ (eq. 12), in world axes, through the flange's Jacobian
    transpose (``ee_frame_world``, 4 × 4, its world pose)."""
    rotation = ee_frame_world[:3, :3]
    force_world = np.zeros(3)
    moment_world = np.zeros(3)
    for i in range(3):
        for k in range(3):
            force_world[i] += rotation[i, k] * lam * wrench[k]
            moment_world[i] += rotation[i, k] * lam * wrench[3 + k]
    add_wrench_torque(jacobian_world, ee_support, ee_frame_world[:3, 3], force_world, moment_world, torque_out)


def translational_spring_wrench(k_t: np.ndarray, g_t: np.ndarray, rotation: np.ndarray,
                                position_m: np.ndarray, factor: float = 1.0) -> np.ndarray:
    """The K_t/G_t part of eqs. (5)–(6), i.e. all of eqs. (17)–(18): body wrench (f, m)
    of the spring ``factor · K_t`` (the wall fields pass σ as the factor, eq. 20)."""
    wrench = np.zeros(6)
    translational_spring_body_wrench(np.asarray(k_t, dtype=float), np.asarray(g_t, dtype=float),
                                     np.asarray(rotation, dtype=float), np.asarray(position_m, dtype=float),
                                     float(factor), wrench)
    return wrench


def spring_energy_and_wrench(g: CoStiffness, rotation_ee_in_desired: np.ndarray,
                             position_ee_in_desired_m: np.ndarray) -> tuple[float, np.ndarray]:
    """(U of eq. 11, body wrench (f, m) of eqs. 5–6) for R^d_7 and p^d_7 (see the kernel)."""
    wrench = np.empty(6)
    energy = spring_energy_and_body_wrench(g.stack, g.has_coupling, np.asarray(rotation_ee_in_desired, dtype=float),
                                           np.asarray(position_ee_in_desired_m, dtype=float), 1.0, wrench)
    return float(energy), wrench
