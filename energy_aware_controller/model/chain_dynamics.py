"""M(q), C(q, q̇) q̇ + g(q), g(q) and the world-frame joint Jacobian of a chain of
one-degree-of-freedom joints, in one compiled call (what ``pinocchio.computeAllTerms``
+ ``computeGeneralizedGravity`` give the tick, without the rest of computeAllTerms
and without a Python round trip per quantity).

Everything is written in world coordinates, spatial vectors ordered (linear, angular)
with the linear part at the world origin, as pinocchio's ``data.J`` (Featherstone,
*Rigid Body Dynamics Algorithms*, 2008, §2 and §5.3 with all quantities expressed in
the ground frame):

* joint axis   S_j = (p_j × ω_j, ω_j) revolute, (a_j, 0) prismatic, with ω_j, a_j the
  joint's axis in world axes and p_j its frame's origin: column j of J;
* body inertia I_j at the world origin from the mass m, the centre of mass c and the
  rotational inertia I_c about it: I_j (v, ω) = (m v − h × ω, h × v + I_O ω) with
  h = m c and I_O = I_c + m (|c|² 1 − c cᵀ);
* velocities   v_j = v_parent + S_j q̇_j;
* bias accelerations (q̈ = 0, gravity as an acceleration of the base)
               a_0 = (−g, 0),  a_j = a_parent + v_j × S_j q̇_j;
* RNEA         f_j = I_j a_j + v_j ×* I_j v_j,  summed from the tip to the base;
               (C q̇ + g)_j = S_jᵀ f_j; g(q) the same with v = 0;
* CRBA         Ic_j = Σ I_k over the subtree of j (a plain sum: one frame for all),
               M_ij = S_iᵀ Ic_j S_j for i = j or an ancestor of j, plus the armature
               on the diagonal.

The kinematic tables are :class:`.forward_kinematics.FramePlacements`'; the
oracle is pinocchio itself (test/core/test_chain_dynamics.py).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from .forward_kinematics import REVOLUTE, FramePlacements, compose_transforms, joint_motion
from ..control.jit import kernel

# columns of the body table: mass (kg), centre of mass in the joint frame (m), rotational
# inertia about the centre of mass in the joint frame (kg m², row-major 3 × 3)
BODY_MASS, BODY_COM, BODY_INERTIA = 0, 1, 4
BODY_COLUMNS = 13


@kernel
def _inertia_times(mass, h, inertia_origin, motion, out):
    """out = I · motion for the spatial inertia (m, h = m c, I_O) at the world origin."""
    v0, v1, v2, w0, w1, w2 = motion[0], motion[1], motion[2], motion[3], motion[4], motion[5]
    out[0] = mass * v0 - (h[1] * w2 - h[2] * w1)
    out[1] = mass * v1 - (h[2] * w0 - h[0] * w2)
    out[2] = mass * v2 - (h[0] * w1 - h[1] * w0)
    for r in range(3):
        out[3 + r] = inertia_origin[r, 0] * w0 + inertia_origin[r, 1] * w1 + inertia_origin[r, 2] * w2
    out[3] += h[1] * v2 - h[2] * v1
    out[4] += h[2] * v0 - h[0] * v2
    out[5] += h[0] * v1 - h[1] * v0


@kernel
def chain_dynamics(q, dq, parents, kinds, axes, q_index, joint_placements, bodies, armature, gravity_world,
                   joints_out, mass_out, jacobian_out, nonlinear_out, gravity_out):
    """Fill ``joints_out`` (oMi, joint 0 the universe), ``mass_out`` (M, both
    triangles), ``jacobian_out`` (6 × n, world frame), ``nonlinear_out`` (C q̇ + g) and
    ``gravity_out`` (g) at (q, q̇): see the module docstring."""
    n_joints = parents.shape[0]
    motion = np.empty((4, 4))
    local = np.empty((4, 4))
    for r in range(4):
        for c in range(4):
            joints_out[0, r, c] = 1.0 if r == c else 0.0
    mass_out[:, :] = 0.0  # pairs on different branches of a tree stay zero
    # one scratch block, viewed per quantity (one allocation instead of a dozen)
    scratch = np.zeros((n_joints, 6 * 5 + 1 + 3 + 9 + 1 + 3 + 9))
    axis_world = scratch[:, 0:6]
    velocity = scratch[:, 6:12]
    acceleration = scratch[:, 12:18]
    force = scratch[:, 18:24]
    gravity_force = scratch[:, 24:30]
    body_mass = scratch[:, 30]
    body_h = scratch[:, 31:34]
    composite_mass = scratch[:, 43]
    composite_h = scratch[:, 44:47]
    body_origin_inertia = np.zeros((n_joints, 3, 3))
    composite_inertia = np.zeros((n_joints, 3, 3))
    for i in range(3):
        acceleration[0, i] = -gravity_world[i]
    small = np.empty((4, 6))
    momentum, bias, com, rotated = small[0], small[1], small[2, :3], small[3, :3]
    for j in range(1, n_joints):
        joint_motion(kinds[j], axes[j], q[q_index[j]], motion)
        compose_transforms(joint_placements[j], motion, local)
        pose = joints_out[j]
        compose_transforms(joints_out[parents[j]], local, pose)
        # the joint's axis in world axes: S_j
        s = axis_world[j]
        for r in range(3):
            direction = pose[r, 0] * axes[j, 0] + pose[r, 1] * axes[j, 1] + pose[r, 2] * axes[j, 2]
            if kinds[j] == REVOLUTE:
                s[3 + r] = direction
            else:
                s[r] = direction
        if kinds[j] == REVOLUTE:
            s[0] = pose[1, 3] * s[5] - pose[2, 3] * s[4]
            s[1] = pose[2, 3] * s[3] - pose[0, 3] * s[5]
            s[2] = pose[0, 3] * s[4] - pose[1, 3] * s[3]
        # the body's inertia at the world origin: m, h = m c, I_O
        m = bodies[j, BODY_MASS]
        for r in range(3):
            com[r] = pose[r, 3] + pose[r, 0] * bodies[j, BODY_COM] + pose[r, 1] * bodies[j, BODY_COM + 1] \
                + pose[r, 2] * bodies[j, BODY_COM + 2]
        com_squared = com[0] * com[0] + com[1] * com[1] + com[2] * com[2]
        inertia_com = bodies[j, BODY_INERTIA:BODY_INERTIA + 9]
        for r in range(3):
            body_h[j, r] = m * com[r]
            for b in range(3):  # row r of R I_c
                rotated[b] = pose[r, 0] * inertia_com[b] + pose[r, 1] * inertia_com[3 + b] \
                    + pose[r, 2] * inertia_com[6 + b]
            for c in range(3):  # (R I_c Rᵀ)[r, c] + m (|c|² δ_rc − c_r c_c)
                value = rotated[0] * pose[c, 0] + rotated[1] * pose[c, 1] + rotated[2] * pose[c, 2] \
                    - m * com[r] * com[c]
                if r == c:
                    value += m * com_squared
                body_origin_inertia[j, r, c] = value
        body_mass[j] = m
        # velocity and bias acceleration (q̈ = 0)
        rate = dq[q_index[j]]
        parent = parents[j]
        v = velocity[j]
        for r in range(6):
            v[r] = velocity[parent, r] + s[r] * rate
        # v × (S q̇): (ω × s_v + v × s_ω, ω × s_ω) q̇
        acc = acceleration[j]
        acc[0] = acceleration[parent, 0] + rate * (v[4] * s[2] - v[5] * s[1] + v[1] * s[5] - v[2] * s[4])
        acc[1] = acceleration[parent, 1] + rate * (v[5] * s[0] - v[3] * s[2] + v[2] * s[3] - v[0] * s[5])
        acc[2] = acceleration[parent, 2] + rate * (v[3] * s[1] - v[4] * s[0] + v[0] * s[4] - v[1] * s[3])
        acc[3] = acceleration[parent, 3] + rate * (v[4] * s[5] - v[5] * s[4])
        acc[4] = acceleration[parent, 4] + rate * (v[5] * s[3] - v[3] * s[5])
        acc[5] = acceleration[parent, 5] + rate * (v[3] * s[4] - v[4] * s[3])
        # f = I a + v ×* (I v); ×*: (ω × f, ω × n + v × f)
        _inertia_times(m, body_h[j], body_origin_inertia[j], acc, force[j])
        _inertia_times(m, body_h[j], body_origin_inertia[j], v, momentum)
        f = force[j]
        f[0] += v[4] * momentum[2] - v[5] * momentum[1]
        f[1] += v[5] * momentum[0] - v[3] * momentum[2]
        f[2] += v[3] * momentum[1] - v[4] * momentum[0]
        f[3] += v[4] * momentum[5] - v[5] * momentum[4] + v[1] * momentum[2] - v[2] * momentum[1]
        f[4] += v[5] * momentum[3] - v[3] * momentum[5] + v[2] * momentum[0] - v[0] * momentum[2]
        f[5] += v[3] * momentum[4] - v[4] * momentum[3] + v[0] * momentum[1] - v[1] * momentum[0]
        _inertia_times(m, body_h[j], body_origin_inertia[j], acceleration[0], gravity_force[j])
    # from the tip to the base: forces and composite inertias are sums in one frame
    composite_mass[:] = body_mass
    composite_h[:, :] = body_h
    composite_inertia[:, :, :] = body_origin_inertia
    for j in range(n_joints - 1, 0, -1):
        s = axis_world[j]
        column = q_index[j]
        nonlinear = 0.0
        gravity = 0.0
        for r in range(6):
            nonlinear += s[r] * force[j, r]
            gravity += s[r] * gravity_force[j, r]
            jacobian_out[r, column] = s[r]
        nonlinear_out[column] = nonlinear
        gravity_out[column] = gravity
        # M column j: S_iᵀ Ic_j S_j for i = j and every ancestor
        _inertia_times(composite_mass[j], composite_h[j], composite_inertia[j], s, bias)
        i = j
        while i > 0:
            row = q_index[i]
            value = 0.0
            for r in range(6):
                value += axis_world[i, r] * bias[r]
            mass_out[row, column] = value
            mass_out[column, row] = value
            i = parents[i]
        mass_out[column, column] += armature[column]
        parent = parents[j]
        if parent > 0:
            composite_mass[parent] += composite_mass[j]
            for r in range(3):
                composite_h[parent, r] += composite_h[j, r]
                for c in range(3):
                    composite_inertia[parent, r, c] += composite_inertia[j, r, c]
            for r in range(6):
                force[parent, r] += force[j, r]
                gravity_force[parent, r] += gravity_force[j, r]


class ChainDynamics:
    """The constant tables of :func:`chain_dynamics` for a pinocchio model whose joints
    :class:`FramePlacements` compiles (``compiled`` is False otherwise)."""

    def __init__(self, model: pin.Model, placements: FramePlacements | None = None):
        self.kinematics = placements if placements is not None else FramePlacements(model, [])
        self.compiled = self.kinematics.compiled and model.nq == model.nv == model.njoints - 1
        n = model.njoints
        self.bodies = np.zeros((n, BODY_COLUMNS))
        for j in range(1, n):
            inertia = model.inertias[j]
            self.bodies[j, BODY_MASS] = inertia.mass
            self.bodies[j, BODY_COM:BODY_COM + 3] = inertia.lever
            self.bodies[j, BODY_INERTIA:BODY_INERTIA + 9] = np.asarray(inertia.inertia).reshape(9)
        self.armature = np.ascontiguousarray(model.armature, dtype=float)
        self.gravity_world = np.ascontiguousarray(model.gravity.linear, dtype=float)
        self.nv = model.nv

    def compute(self, q_rad: np.ndarray, dq_rad_per_s: np.ndarray, joints_out: np.ndarray, mass_out: np.ndarray,
                jacobian_out: np.ndarray, nonlinear_out: np.ndarray, gravity_out: np.ndarray) -> None:
        """Fill the outputs at (q, q̇) (compiled models only): see :func:`chain_dynamics`."""
        t = self.kinematics
        chain_dynamics(q_rad, dq_rad_per_s, t.parents, t.kinds, t.axes, t.q_index, t.joint_placements, self.bodies,
                       self.armature, self.gravity_world, joints_out, mass_out, jacobian_out, nonlinear_out,
                       gravity_out)
