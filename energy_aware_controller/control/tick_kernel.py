"""Eq. (2) for one tick, composed from one compiled kernel per term (the numeric part
of :meth:`EnergyAwareController.compute_checked`):

    τ = τ_Motion − τ_Damping − τ_CC + τ_JLA + τ_field damping + C(q, q̇) q̇ + g(q)

then the control loop's torque shaping. Each term is computed in its own module:

* the loop's stability budget, shared by every feedback term (:mod:`.loop_stability`);
* τ_Motion, the spatial spring (:mod:`.spatial_spring`), scaled by λ
  (:mod:`.energy_scaling`), its rise limited (:mod:`.saturation`);
* τ_JLA, the joint-limit field (:mod:`.joint_limit_field`);
* τ_CC, the virtual walls (:mod:`.virtual_walls`);
* the damping inside the fields, the approach braking and the soft velocity limits
  (:mod:`.field_damping`);
* τ_Damping = β B q̇ (:mod:`.damping_injection`);
* saturation and the rate limit of the task part (:mod:`.saturation`).

:func:`controller_tick` reads the kinematics and dynamics as given; the controller calls
one of two entry points: :func:`chain_controller_tick` computes them itself
(:mod:`..model.chain_dynamics`, :mod:`..model.forward_kinematics`), :func:`pinocchio_controller_tick`
takes pinocchio's (from :class:`~.robot_state.RobotState`, for models the chain tables
do not cover). The constant inputs are the named tuples of :mod:`.tick_inputs`. One
compiled call per tick; each returns a fresh record (a tick's record is never
overwritten by the next tick), laid out as :func:`record_layout` says, its rows and
entries the constants below; :mod:`.controller` is the only caller.
"""
from __future__ import annotations

import numpy as np

from ..model.chain_dynamics import chain_dynamics
from .damping_injection import add_damping_injection, beta_stability_cap, damped_velocity
from .energy_scaling import kinetic_energy, rise_limited_energy_scaling
from .field_damping import add_budgeted_joint_limit_damping, add_wall_and_velocity_damping
from ..model.forward_kinematics import frames_from_joints
from .jit import kernel
from .joint_limit_field import add_joint_limit_torque
from .loop_stability import joint_budget
from .saturation import largest_magnitude, limit_motion_rise, saturate_torque, shape_torque_into
from .spatial_spring import add_spring_torque, pose_in_base, spring_stiffness_cap, spring_to_goal
from .tick_inputs import (chain_tables_from_packed, joint_tables_from_packed, point_tables_from_packed,
                          settings_from_packed)
from .virtual_walls import add_wall_field
from .wall_pairs import PAIR_COLUMNS

# rows of the torque output (N m; SATURATED is 1.0 where the joint was clipped). The
# shaped rows: COMMAND (what the loop sends), TASK (its rate-limited task part),
# RATE_LIMITED and COMMAND_SATURATED (1.0 where so)
(TORQUE, UNSATURATED, MOTION, DAMPING, WALL, JOINT_LIMIT, FIELD_DAMPING, CORIOLIS, GRAVITY, SATURATED,
 COMMAND, TASK, RATE_LIMITED, COMMAND_SATURATED) = range(14)
TORQUE_ROWS = 14

# entries of the scalar output
(E_TOTAL, T_KINETIC, U_SPRING, LAMBDA, P_MOTION, BETA, BETA_CAPPED, MIN_WALL_DISTANCE, MAX_JLA_TORQUE,
 ACTIVE_PAIRS, SPRING_CAP_SCALE, MOTION_SCALE, MOTION_PEAK, MOTION_RISE_SCALE, BRAKING_PAIRS,
 CAPPED_WALL_PAIRS) = range(16)
VALUES = 16

# frames input: 0 the end-effector, 1 the base, then the used constrained points' link frames
EE_FRAME, BASE_FRAME, FIRST_POINT_FRAME = 0, 1, 2


def record_layout(n: int, n_points: int, n_used: int, n_walls: int) -> tuple[int, int, int, int, int, int]:
    """Offsets in the record an entry point returns: torques (TORQUE_ROWS × n), values
    (VALUES), end-effector pose (3 × 4), point distances (n_points), pairs (U × W ×
    PAIR_COLUMNS), and the end."""
    torques = 0
    values = torques + TORQUE_ROWS * n
    ee = values + VALUES
    distances = ee + 12
    pairs = distances + n_points
    return torques, values, ee, distances, pairs, pairs + n_used * n_walls * PAIR_COLUMNS


@kernel
def controller_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal, stiffness_scale, period_s,
                    last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, bound_table, joints,
                    points, wall_table):
    """One tick: the record of :func:`record_layout`. ``frames`` (EE_FRAME, BASE_FRAME,
    then the used points' link frames) are world poses (4 × 4); ``goal`` is [R | p]
    (3 × 4) in the base frame; ``stiffness_scale`` ∈ [0, 1] multiplies the spring;
    ``period_s`` is the measured loop period (0: unknown; the stability caps use
    ``settings.loop_period_s``, :mod:`.loop_stability`); ``last_task_nm``,
    ``max_change_nm``: the rate limit of the shaping (an empty array: none);
    ``last_scales``: λ, the motion scale, β and the motion peak of the last tick, as far
    as the loop keeps them (:mod:`.control_loop`). ``settings``, ``joints``, ``points``:
    the named tuples of :mod:`.tick_inputs`; ``bound_table``:
    :func:`.loop_stability.stiffness_bound_table`; ``wall_table``:
    :func:`.wall_definitions.wall_table`."""
    n = q.shape[0]
    torques = np.zeros((TORQUE_ROWS, n))
    motion, field_damping = torques[MOTION], torques[FIELD_DAMPING]
    kinetic = kinetic_energy(mass, dq)
    budget = joint_budget(mass, joints.damping_nms_per_rad, settings, bound_table)
    damping_dq = damped_velocity(joints.damping_nms_per_rad, budget.initial_damping_shrink, dq)

    # τ_Motion: the spring to the goal, eqs. (4)-(9), its energy scaled by λ, eqs. (10)-(12)
    ee_frame = frames[EE_FRAME]
    spring_cap_scale = spring_stiffness_cap(jacobian_world, joints.ee_support, ee_frame, stiffness_scale, settings,
                                            budget)
    ee = pose_in_base(ee_frame, frames[BASE_FRAME], settings.base_is_world)
    wrench = np.empty(6)
    spring = spring_to_goal(ee, goal, co_stiffness_stack, settings.has_coupling, stiffness_scale * spring_cap_scale,
                            wrench)
    lam = rise_limited_energy_scaling(kinetic, spring, settings, last_scales)
    add_spring_torque(jacobian_world, joints.ee_support, ee_frame, lam, wrench, motion)
    motion_rise_scale, motion_peak = limit_motion_rise(motion, last_scales, period_s, settings)

    # τ_JLA, eqs. (23)-(24), then the constraint fields' damping in what the budget leaves
    jla_stiffness = add_joint_limit_torque(q, joints.joint_limits, settings, budget, torques[JOINT_LIMIT])
    add_budgeted_joint_limit_damping(jla_stiffness, budget.mass_diagonal, dq, settings.joint_limit_damping_ratio,
                                     budget.remaining, field_damping)
    # τ_CC, eqs. (16)-(22)
    walls = add_wall_field(frames[FIRST_POINT_FRAME:], points, wall_table, jacobian_world, joints.point_supports,
                           settings, budget, torques[WALL])
    braking_pairs, field_gain_taken = add_wall_and_velocity_damping(
        walls, jacobian_world, joints.point_supports, dq, joints.soft_velocity_limit_rad_per_s,
        joints.velocity_limit_gain_nms_per_rad, settings, budget, field_damping)

    # τ_Damping, eqs. (13)-(15), in what the budget leaves for β
    beta_cap = beta_stability_cap(joints.damping_nms_per_rad, budget, field_gain_taken)
    beta, beta_capped, motion_scale, motion_power = add_damping_injection(motion, damping_dq, dq, settings, beta_cap,
                                                                          last_scales, torques[DAMPING])

    # eq. (2), saturated; then the loop's shaping of the same sum
    for i in range(n):
        if settings.compensate_coriolis:
            torques[CORIOLIS, i] = nonlinear[i] - gravity[i]
        if settings.compensate_gravity:
            torques[GRAVITY, i] = gravity[i]
        torques[UNSATURATED, i] = (motion[i] - torques[DAMPING, i] - torques[WALL, i] + torques[JOINT_LIMIT, i]
                                   + field_damping[i] + torques[CORIOLIS, i] + torques[GRAVITY, i])
    saturate_torque(torques[UNSATURATED], joints.torque_limits_nm, torques[TORQUE], torques[SATURATED])
    shape_torque_into(torques[UNSATURATED], torques[JOINT_LIMIT], field_damping, torques[WALL], last_task_nm,
                      max_change_nm, joints.torque_limits_nm, torques[COMMAND], torques[TASK], torques[RATE_LIMITED],
                      torques[COMMAND_SATURATED])

    values = np.zeros(VALUES)
    values[E_TOTAL] = kinetic + spring
    values[T_KINETIC] = kinetic
    values[U_SPRING] = spring
    values[LAMBDA] = lam
    values[P_MOTION] = motion_power
    values[BETA] = beta
    values[BETA_CAPPED] = 1.0 if beta_capped else 0.0
    values[MIN_WALL_DISTANCE] = walls.min_distance_m
    values[MAX_JLA_TORQUE] = largest_magnitude(torques[JOINT_LIMIT])
    values[ACTIVE_PAIRS] = walls.active_pairs
    values[SPRING_CAP_SCALE] = spring_cap_scale
    values[MOTION_SCALE] = motion_scale
    values[MOTION_PEAK] = motion_peak
    values[MOTION_RISE_SCALE] = motion_rise_scale
    values[BRAKING_PAIRS] = braking_pairs
    values[CAPPED_WALL_PAIRS] = walls.capped_pairs
    return _record(torques, values, ee, walls.point_distances_m, walls.pairs)


@kernel
def _record(torques, values, ee, point_distances, pairs):
    """The outputs in one array (:func:`record_layout`): each returned array costs the
    caller about as much as the tick's arithmetic."""
    size_torques, size_pairs = torques.size, pairs.size
    record = np.empty(size_torques + VALUES + 12 + point_distances.size + size_pairs)
    record[:size_torques] = torques.ravel()
    at = size_torques
    record[at:at + VALUES] = values
    at += VALUES
    record[at:at + 12] = ee.ravel()
    at += 12
    record[at:at + point_distances.size] = point_distances
    at += point_distances.size
    record[at:at + size_pairs] = pairs.ravel()
    return record


@kernel
def pinocchio_controller_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal, stiffness_scale,
                              period_s, last_task_nm, max_change_nm, last_scales, co_stiffness_stack, packed_settings,
                              joint_rows, point_rows, wall_table, n_points):
    """One tick from the dynamics and frames given (pinocchio's): :func:`controller_tick`
    on the packed constants of :mod:`.tick_inputs`."""
    settings, bound_table, _ = settings_from_packed(packed_settings)
    return controller_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal, stiffness_scale, period_s,
                           last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, bound_table,
                           joint_tables_from_packed(q.shape[0], joint_rows),
                           point_tables_from_packed(point_rows, wall_table.shape[0], n_points), wall_table)


@kernel
def chain_controller_tick(q, dq, joint_table, frame_table, goal, stiffness_scale, period_s, last_task_nm,
                          max_change_nm, last_scales, co_stiffness_stack, packed_settings, joint_rows, point_rows,
                          wall_table, n_points):
    """One tick with M, J, C q̇ + g, g and the frames computed from the chain's tables
    (:mod:`..model.chain_dynamics`, :mod:`..model.forward_kinematics`): :func:`controller_tick` on the
    packed constants of :mod:`.tick_inputs`."""
    n = q.shape[0]
    settings, bound_table, gravity_world = settings_from_packed(packed_settings)
    chain = chain_tables_from_packed(n, joint_table, frame_table, gravity_world)
    joints_world = np.empty((chain.parents.shape[0], 4, 4))
    mass = np.empty((n, n))
    jacobian_world = np.empty((6, n))
    nonlinear = np.empty(n)
    gravity = np.empty(n)
    frames = np.empty((chain.frame_joints.shape[0], 4, 4))
    chain_dynamics(q, dq, chain.parents, chain.kinds, chain.axes, chain.q_index, chain.joint_placements, chain.bodies,
                   chain.armature, chain.gravity_world_m_per_s2, joints_world, mass, jacobian_world, nonlinear, gravity)
    frames_from_joints(joints_world, chain.frame_joints, chain.frame_placements_in_joint, frames)
    return controller_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal, stiffness_scale, period_s,
                           last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, bound_table,
                           joint_tables_from_packed(n, joint_rows),
                           point_tables_from_packed(point_rows, wall_table.shape[0], n_points), wall_table)
