"""The tick's constant inputs by name: named tuples the compiled kernels read by field.

Inside the kernels the tick's constants are named tuples (numba passes them as structs,
at no cost): ``settings.energy_limit_j`` reads where λ is computed
(:mod:`.energy_scaling`) as it reads in the configuration.

* :class:`TickSettings`: the scalars of eq. (2) and of the loop's stability caps, built
  from the configuration by :func:`tick_settings` (flags are 1.0 / 0.0 in the kernels);
* :class:`JointTables`: what each joint carries (B_init, torque limits, the joint-limit
  field's table, the soft velocity limits, the joints that move each point);
* :class:`PointTables`: the constrained points some enabled wall acts on;
* :class:`ChainTables`: the kinematic chain for :mod:`..model.chain_dynamics` and
  :mod:`..model.forward_kinematics` (the tick computes M, J, C q̇ + g, g and the frames itself).

Across the call from Python they travel packed, as a few float arrays: numba types an
array argument in C, but a named tuple in Python, field by field, at every call — a
large part of a tick. Each ``pack_*`` function here and the kernel that unpacks its
array (``*_from_packed``, inside the compiled tick) are the only places that know a
packed layout; the settings' layout is :class:`TickSettings`' field order.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from .jit import inlined_kernel
from .loop_stability import STIFFNESS_TABLE_POINTS, stiffness_bound_table, velocity_feedback_bound

TickSettings = namedtuple("TickSettings", (
    "energy_limit_j",                    # E_max of eq. (10)
    "power_limit_w",                     # P_max of eq. (15)
    "compensate_coriolis",               # flag: add C(q, q̇) q̇
    "compensate_gravity",                # flag: add g(q)
    "joint_limits_enabled",              # flag: eq. (23) on
    "joint_limit_gain",                  # Ω of eq. (23), N m rad²
    "joint_limit_saturation_rad",        # the field's distances are clamped to this
    "joint_limit_damping_ratio",         # ζ of the joint-limit field damping
    "velocity_limits_enabled",           # flag: the soft velocity limits on
    "base_is_world",                     # flag: the base frame is the world frame
    "has_coupling",                      # flag: G_c ≠ 0
    "stability_caps",                    # flag: the loop's stability caps on (loop_stability.py)
    "loop_period_s",                     # the period the caps assume (s)
    "velocity_feedback_bound",           # α bound of the loop's delay (loop_stability.py)
    "stability_gain_margin",             # the caps keep the gains this far below the bounds
    "spring_translational_max_n_per_m",  # λ_max(K_t)
    "spring_rotational_max_nm_per_rad",  # λ_max(K_r)
    "spring_coupling_max_n_per_rad",     # σ_max(K_c)
    "scale_rise_per_tick",               # λ's and the motion scale's rise per tick (cap 4)
    "power_cap_rate_per_tick",           # β's and the motion scale's change per tick (cap 5)
    "motion_rise_nm_per_s",              # the motion torque's rise limit
    "motion_rise_free_nm",               # below this size the motion torque is not rise-limited
    "approach_deceleration_m_per_s2",    # the walls' approach braking (field_damping.py); 0 = off
    "approach_time_constant_s",          # the approach braking's time constant
))

JointTables = namedtuple("JointTables", (
    "damping_nms_per_rad",               # B_init (n × n)
    "torque_limits_nm",                  # |τ| limit per joint
    "joint_limits",                      # rows: lower limit, upper limit, activation distance (rad)
    "soft_velocity_limit_rad_per_s",     # zeros when the soft velocity limits are off
    "velocity_limit_gain_nms_per_rad",
    "ee_support",                        # 1.0 for the joints that move the end-effector
    "point_supports",                    # U × n: the joints that move each used point
))

PointTables = namedtuple("PointTables", (
    "offsets_in_link_m",                 # U × 3: each used point's offset in its link frame
    "radii_m",                           # U
    "wall_acts",                         # U × W: 1.0 where enabled wall w acts on used point u
    "indices",                           # U: each used point's index in the configuration's points
    "count",                             # the configuration's number of points
))

ChainTables = namedtuple("ChainTables", (
    "parents", "kinds", "q_index",       # per pinocchio joint (row 0 the universe)
    "axes",                              # njoints × 3
    "joint_placements",                  # njoints × 4 × 4, in the parent
    "bodies",                            # njoints × chain_dynamics.BODY_COLUMNS
    "armature",                          # n: the rotor inertia added to M's diagonal
    "gravity_world_m_per_s2",
    "frame_joints",                      # per frame the tick reads: its parent joint
    "frame_placements_in_joint",         # per frame: its placement in that joint (4 × 4)
))


def kernel_array(values, dtype=float) -> np.ndarray:
    """``values`` as the kernels are compiled for: C-contiguous, writable (a copy only
    when it is not already)."""
    array = np.ascontiguousarray(values, dtype=dtype)
    return array if array.flags.writeable else array.copy()


# -- settings -------------------------------------------------------------------------------
def tick_settings(config, *, joint_limit_gain: float, joint_limit_saturation_rad: float,
                  velocity_limits_enabled: bool, base_is_world: bool, has_coupling: bool) -> TickSettings:
    """The :class:`TickSettings` of a :class:`..config.controller_config.ControllerConfig`; the joint-limit
    field's and the model's values as the controller validated them."""
    stiffness = config.stiffness
    return TickSettings(
        energy_limit_j=float(config.energy_limit_j),
        power_limit_w=float(config.power_limit_w),
        compensate_coriolis=bool(config.compensate_coriolis),
        compensate_gravity=bool(config.compensate_gravity),
        joint_limits_enabled=bool(config.joint_limits.enabled),
        joint_limit_gain=float(joint_limit_gain),
        joint_limit_saturation_rad=float(joint_limit_saturation_rad),
        joint_limit_damping_ratio=float(config.joint_limits.damping_ratio),
        velocity_limits_enabled=bool(velocity_limits_enabled),
        base_is_world=bool(base_is_world),
        has_coupling=bool(has_coupling),
        stability_caps=bool(config.stability_caps),
        loop_period_s=float(config.loop_period_s),
        velocity_feedback_bound=float(velocity_feedback_bound(config.loop_delay_ticks)),
        stability_gain_margin=float(config.stability_gain_margin),
        spring_translational_max_n_per_m=_largest_eigenvalue(stiffness.translational_n_per_m),
        spring_rotational_max_nm_per_rad=_largest_eigenvalue(stiffness.rotational_nm_per_rad),
        spring_coupling_max_n_per_rad=float(np.linalg.norm(stiffness.coupling_n_per_rad, 2)),
        scale_rise_per_tick=float(config.scale_rise_per_s * config.loop_period_s),
        power_cap_rate_per_tick=float(config.power_cap_rate_per_s * config.loop_period_s),
        motion_rise_nm_per_s=float(config.motion_torque_rise_nm_per_s),
        motion_rise_free_nm=float(config.motion_torque_rise_free_nm),
        approach_deceleration_m_per_s2=float(config.wall_approach_deceleration_m_per_s2),
        approach_time_constant_s=float(config.wall_approach_time_constant_s),
    )


def _largest_eigenvalue(matrix: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(0.5 * (matrix + matrix.T)).max())


SETTINGS_FIELDS = len(TickSettings._fields)


def pack_settings(settings: TickSettings, loop_delay_ticks: int, gravity_world_m_per_s2) -> np.ndarray:
    """The settings' fields in their order, then loop_stability's stiffness-bound table
    for the loop's delay, then gravity (world, m/s²): :func:`settings_from_packed`."""
    return kernel_array(np.concatenate((np.array(settings, dtype=float), stiffness_bound_table(loop_delay_ticks),
                                        np.asarray(gravity_world_m_per_s2, dtype=float))))


@inlined_kernel
def settings_from_packed(packed):
    """(:class:`TickSettings`, the stiffness-bound table, gravity) of :func:`pack_settings`'
    array: the fields by position, in their order."""
    p = packed
    settings = TickSettings(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13],
                            p[14], p[15], p[16], p[17], p[18], p[19], p[20], p[21], p[22], p[23])
    table_end = SETTINGS_FIELDS + STIFFNESS_TABLE_POINTS
    return settings, packed[SETTINGS_FIELDS:table_end], packed[table_end:table_end + 3]


# -- joints and points ------------------------------------------------------------------------
def pack_joint_rows(tables: JointTables) -> np.ndarray:
    """The joint tables as rows n long: B_init (n rows), the torque limits, the
    joint-limit table (3 rows), the soft velocity limits and their gain, the end-effector's
    support, then each used point's (U rows): :func:`joint_tables_from_packed`."""
    return kernel_array(np.vstack((tables.damping_nms_per_rad, tables.torque_limits_nm, tables.joint_limits,
                                   tables.soft_velocity_limit_rad_per_s, tables.velocity_limit_gain_nms_per_rad,
                                   tables.ee_support, tables.point_supports)))


@inlined_kernel
def joint_tables_from_packed(n, rows):
    """The :class:`JointTables` of :func:`pack_joint_rows`' rows (views, no copies)."""
    return JointTables(rows[:n], rows[n], rows[n + 1:n + 4], rows[n + 4], rows[n + 5], rows[n + 6], rows[n + 7:])


def pack_point_rows(tables: PointTables) -> np.ndarray:
    """One row per used point: its offset in the link (3), radius, the walls acting on
    it (W), its index: :func:`point_tables_from_packed`."""
    n_used = tables.indices.shape[0]
    return kernel_array(np.hstack((np.asarray(tables.offsets_in_link_m).reshape(n_used, 3),
                                   np.asarray(tables.radii_m).reshape(n_used, 1),
                                   np.asarray(tables.wall_acts, dtype=float),
                                   np.asarray(tables.indices, dtype=float).reshape(n_used, 1))))


@inlined_kernel
def point_tables_from_packed(rows, n_walls, n_points):
    """The :class:`PointTables` of :func:`pack_point_rows`' rows (views, but for the indices)."""
    n_used = rows.shape[0]
    indices = np.empty(n_used, dtype=np.int64)
    for u in range(n_used):
        indices[u] = int(rows[u, 4 + n_walls])
    return PointTables(rows[:, :3], rows[:, 3], rows[:, 4:4 + n_walls], indices, n_points)


# -- the kinematic chain ----------------------------------------------------------------------
# a joint's row: parent, kind, q index, axis (3), placement in the parent (4 × 4), body (13),
# armature; a frame's row: its parent joint, its placement in it (4 × 4)
_J_PARENT, _J_KIND, _J_Q_INDEX, _J_AXIS, _J_PLACEMENT, _J_BODY, _J_ARMATURE, _JOINT_COLUMNS = 0, 1, 2, 3, 6, 22, 35, 36
_F_JOINT, _F_PLACEMENT, _FRAME_COLUMNS = 0, 1, 17


def pack_chain(placements, chain) -> tuple[np.ndarray, np.ndarray]:
    """(joint table, frame table) of a :class:`..model.forward_kinematics.FramePlacements` and
    its :class:`..model.chain_dynamics.ChainDynamics`: :func:`chain_tables_from_packed` (gravity
    travels with the settings, :func:`pack_settings`)."""
    joint_table = np.zeros((placements.parents.shape[0], _JOINT_COLUMNS))
    joint_table[:, _J_PARENT] = placements.parents
    joint_table[:, _J_KIND] = placements.kinds
    joint_table[:, _J_Q_INDEX] = placements.q_index
    joint_table[:, _J_AXIS:_J_AXIS + 3] = placements.axes
    joint_table[:, _J_PLACEMENT:_J_PLACEMENT + 16] = placements.joint_placements.reshape(-1, 16)
    joint_table[:, _J_BODY:_J_BODY + 13] = chain.bodies
    joint_table[1:, _J_ARMATURE] = chain.armature[placements.q_index[1:]] if chain.compiled else 0.0
    frame_table = np.zeros((len(placements.frame_joints), _FRAME_COLUMNS))
    frame_table[:, _F_JOINT] = placements.frame_joints
    frame_table[:, _F_PLACEMENT:] = placements.frame_placements_in_joint.reshape(-1, 16)
    return kernel_array(joint_table), kernel_array(frame_table)


@inlined_kernel
def chain_tables_from_packed(n, joint_table, frame_table, gravity_world_m_per_s2):
    """The :class:`ChainTables` of :func:`pack_chain`'s tables, for n joint velocities."""
    n_joints = joint_table.shape[0]
    parents = np.empty(n_joints, dtype=np.int64)
    kinds = np.empty(n_joints, dtype=np.int64)
    q_index = np.empty(n_joints, dtype=np.int64)
    axes = np.ascontiguousarray(joint_table[:, _J_AXIS:_J_AXIS + 3])
    joint_placements = np.empty((n_joints, 4, 4))
    bodies = np.ascontiguousarray(joint_table[:, _J_BODY:_J_BODY + 13])
    armature = np.zeros(n)
    for j in range(n_joints):
        parents[j] = int(joint_table[j, _J_PARENT])
        kinds[j] = int(joint_table[j, _J_KIND])
        q_index[j] = int(joint_table[j, _J_Q_INDEX])
        for r in range(4):
            for c in range(4):
                joint_placements[j, r, c] = joint_table[j, _J_PLACEMENT + 4 * r + c]
        if j > 0:
            armature[q_index[j]] = joint_table[j, _J_ARMATURE]
    n_frames = frame_table.shape[0]
    frame_joints = np.empty(n_frames, dtype=np.int64)
    frame_placements = np.empty((n_frames, 4, 4))
    for f in range(n_frames):
        frame_joints[f] = int(frame_table[f, _F_JOINT])
        for r in range(4):
            for c in range(4):
                frame_placements[f, r, c] = frame_table[f, _F_PLACEMENT + 4 * r + c]
    return ChainTables(parents, kinds, q_index, axes, joint_placements, bodies, armature, gravity_world_m_per_s2,
                       frame_joints, frame_placements)
