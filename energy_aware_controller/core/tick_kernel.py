"""Eq. (2) for one tick as one compiled kernel (the numeric part of
:meth:`EnergyAwareController.compute_checked`).

    τ = τ_Motion − τ_Damping − τ_CC + τ_JLA + τ_field damping + C(q, q̇) q̇ + g(q)

then the control loop's torque shaping (rate limit of the task part, saturation:
:func:`.saturation.shape_torque_into`). :func:`controller_tick` reads the kinematics
and dynamics as given; the controller calls one of two entry points on packed tables:
:func:`chain_controller_tick` computes them itself (:mod:`.chain_dynamics`,
:mod:`.forward_kinematics`), :func:`pinocchio_controller_tick` takes pinocchio's (from
:class:`~.robot_state.RobotState`, for models the chain tables do not cover). One
compiled call per tick; each returns a fresh record (a tick's record is never
overwritten by the next tick). The layouts of inputs and outputs are the constants
below; :mod:`.controller` is the only caller.
"""
from __future__ import annotations

import numpy as np

from .chain_dynamics import chain_dynamics
from .damping_injection import inject_damping
from .energy_scaling import energy_scaling_factor
from .field_damping import (add_velocity_limit_damping, allowed_approach_speed_m_per_s, approach_braking_gain,
                            wall_damping_coefficient)
from .forward_kinematics import frames_from_joints
from .jit import kernel
from .loop_stability import (B_INIT_SHARE, SPRING_SHARE, STIFFNESS_TABLE_POINTS, capped_joint_limit_stiffness,
                             interpolated_bound)
from .joint_limit_field import capped_joint_limit_torque_and_stiffness, joint_limit_torque_and_stiffness
from .robot_state import add_wrench_torque, directional_jacobian_row
from .saturation import saturate_torque, shape_torque_into
from .small_linalg import cholesky_lower, inverse_quadratic_form
from .spatial_spring import spring_energy_and_body_wrench
from .virtual_walls import (PAIR_ACTIVE, PAIR_COLUMNS, PAIR_DAMPING, PAIR_NORMAL, PAIR_SATURATION, PAIR_SIGNED,
                            PAIR_STIFFNESS, PAIR_WRENCH, cap_wall_stiffness, evaluate_wall_field)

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

# entries of the settings input (constant for a configuration)
(E_MAX, P_MAX, COMPENSATE_CORIOLIS, COMPENSATE_GRAVITY, JLA_ENABLED, JLA_GAIN, JLA_SATURATION,
 JLA_DAMPING_RATIO, VELOCITY_LIMITS, BASE_IS_WORLD, HAS_COUPLING, STABILITY_CAPS, LOOP_PERIOD, ALPHA_BOUND,
 GAIN_MARGIN, SPRING_TRANSLATIONAL_MAX, SPRING_ROTATIONAL_MAX, SPRING_COUPLING_MAX, SCALE_RISE, POWER_CAP_RATE,
 MOTION_RISE, MOTION_RISE_FREE, APPROACH_DECELERATION, APPROACH_TIME_CONSTANT) = range(24)
SETTINGS = 24

# frames input: 0 the end-effector, 1 the base, then the used constrained points' link frames
EE_FRAME, BASE_FRAME, FIRST_POINT_FRAME = 0, 1, 2


@kernel
def controller_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal_rotation, goal_position_m,
                    stiffness_scale, period_s, last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, damping,
                    torque_limits, joint_limit_table, velocity_limits, wall_table, wall_acts, point_table, supports,
                    used_points, n_points):
    """One tick. ``stiffness_scale`` ∈ [0, 1] multiplies the spring; ``period_s`` is the
    measured loop period (0: unknown; the stability caps use the configured ``LOOP_PERIOD``,
    :mod:`.loop_stability`); ``last_task_nm``, ``max_change_nm``: the
    rate limit of the shaping (an empty array: none). ``point_table`` (U × 4): offset in
    the link frame and radius of each used point; ``supports`` (1 + U) × n: the joints
    moving the end-effector, then each used point; ``velocity_limits`` rows: soft limit,
    gain. Returns (torques TORQUE_ROWS × n, values, end-effector pose in the base frame
    3 × 4 = [R | p], per-point smallest wall distance (n_points, +inf where no wall
    acts), wall pairs U × W × PAIR_COLUMNS)."""
    n = q.shape[0]
    torques = np.zeros((TORQUE_ROWS, n))
    values = np.zeros(VALUES)
    mass_diagonal = np.empty(n)
    damping_diagonal = np.empty(n)
    kinetic = 0.0
    for i in range(n):
        mass_diagonal[i] = mass[i, i]
        damping_diagonal[i] = max(damping[i, i], 1e-12)
        row = 0.0
        for j in range(n):
            row += mass[i, j] * dq[j]
        kinetic += 0.5 * dq[i] * row

    # the loop's stability caps (loop_stability.py): each joint's velocity-feedback budget
    # alpha_cap m_i / dt, m_i = 1 / (M^-1)_ii the lightest inertia the joint shows
    mass_factor, have_cholesky = cholesky_lower(mass)
    caps = settings[STABILITY_CAPS] != 0.0 and have_cholesky
    cap_period = settings[LOOP_PERIOD]  # the configured period: one long gap is no loop period
    alpha_bound = settings[ALPHA_BOUND]
    alpha_cap = alpha_bound / settings[GAIN_MARGIN]
    inertia = np.empty(n)
    budget = np.full(n, np.inf)
    unit = np.zeros(n)
    for i in range(n):
        if caps:
            unit[i] = 1.0
            inertia[i] = 1.0 / inverse_quadratic_form(mass_factor, unit)
            unit[i] = 0.0
            budget[i] = alpha_cap * inertia[i] / cap_period
        else:
            inertia[i] = mass_diagonal[i]
    # B_init within its share of the budget: B_eff = D^1/2 B D^1/2, D_ii = min(1, share_i / B_ii)
    shrink = np.empty(n)
    for i in range(n):
        shrink[i] = np.sqrt(min(1.0, B_INIT_SHARE * budget[i] / damping_diagonal[i]))
    damping_dq = np.zeros(n)
    remaining = np.empty(n)
    for i in range(n):
        for j in range(n):
            damping_dq[i] += shrink[i] * shrink[j] * damping[i, j] * dq[j]
        remaining[i] = max(budget[i] - shrink[i] * shrink[i] * damping[i, i], 0.0)

    # the spring's joint stiffness within its share of each joint's stiffness budget: one
    # scale for the whole spring (loop_stability.py, cap 3)
    stiffness_budget = np.full(n, np.inf)
    spring_kappa = np.zeros(n)  # the spring's normalised joint stiffness, after its cap
    spring_cap_scale = 1.0
    if caps:
        table = settings[STIFFNESS_TABLE:STIFFNESS_TABLE + STIFFNESS_TABLE_POINTS]
        at_budget = interpolated_bound(alpha_cap, table, alpha_bound)
        ee_point = frames[EE_FRAME, :3, 3]
        for i in range(n):
            alpha_b = (budget[i] - remaining[i]) * cap_period / inertia[i]
            stiffness_budget[i] = min(interpolated_bound(alpha_b, table, alpha_bound), at_budget) \
                / settings[GAIN_MARGIN]
            if supports[0, i] == 0.0:
                continue
            w0, w1, w2 = jacobian_world[3, i], jacobian_world[4, i], jacobian_world[5, i]
            v0 = jacobian_world[0, i] - (ee_point[1] * w2 - ee_point[2] * w1)
            v1 = jacobian_world[1, i] - (ee_point[2] * w0 - ee_point[0] * w2)
            v2 = jacobian_world[2, i] - (ee_point[0] * w1 - ee_point[1] * w0)
            linear, angular = v0 * v0 + v1 * v1 + v2 * v2, w0 * w0 + w1 * w1 + w2 * w2
            joint_stiffness = stiffness_scale * (settings[SPRING_TRANSLATIONAL_MAX] * linear
                                                 + settings[SPRING_ROTATIONAL_MAX] * angular
                                                 + 2.0 * settings[SPRING_COUPLING_MAX] * np.sqrt(linear * angular))
            kappa = joint_stiffness * cap_period * cap_period / inertia[i]
            spring_kappa[i] = kappa
            if kappa > 0.0:
                spring_cap_scale = min(spring_cap_scale, SPRING_SHARE * stiffness_budget[i] / kappa)
        stiffness_scale *= spring_cap_scale
        for i in range(n):
            spring_kappa[i] *= spring_cap_scale

    # the end-effector in the base frame
    ee_rotation_world = frames[EE_FRAME, :3, :3]
    ee_position_world = frames[EE_FRAME, :3, 3]
    ee = np.empty((3, 4))
    if settings[BASE_IS_WORLD] != 0.0:
        ee[:, :3] = ee_rotation_world
        ee[:, 3] = ee_position_world
    else:
        base = frames[BASE_FRAME]
        for i in range(3):
            for j in range(3):
                ee[i, j] = base[0, i] * ee_rotation_world[0, j] + base[1, i] * ee_rotation_world[1, j] \
                    + base[2, i] * ee_rotation_world[2, j]
            ee[i, 3] = base[0, i] * (ee_position_world[0] - base[0, 3]) + base[1, i] * (ee_position_world[1]
                                                                                       - base[1, 3]) \
                + base[2, i] * (ee_position_world[2] - base[2, 3])

    # spatial spring, eqs. (4)-(7), (11): H^d_7 = (H^0_d)^-1 H^0_7 (in the base frame)
    rotation_ee_in_desired = np.empty((3, 3))
    position_ee_in_desired = np.empty(3)
    for i in range(3):
        for j in range(3):
            rotation_ee_in_desired[i, j] = goal_rotation[0, i] * ee[0, j] + goal_rotation[1, i] * ee[1, j] \
                + goal_rotation[2, i] * ee[2, j]
        position_ee_in_desired[i] = goal_rotation[0, i] * (ee[0, 3] - goal_position_m[0]) \
            + goal_rotation[1, i] * (ee[1, 3] - goal_position_m[1]) + goal_rotation[2, i] * (ee[2, 3]
                                                                                         - goal_position_m[2])
    wrench = np.empty(6)
    spring = spring_energy_and_body_wrench(co_stiffness_stack, settings[HAS_COUPLING] != 0.0, rotation_ee_in_desired,
                                           position_ee_in_desired, stiffness_scale, wrench)
    spring = max(spring, 0.0)  # ≥ 0 analytically; clip round-off at the goal
    lam = energy_scaling_factor(kinetic, spring, settings[E_MAX])
    limit_rise = last_scales.shape[0] >= 2 and settings[SCALE_RISE] > 0.0
    if limit_rise:  # λ falls at once, rises at most SCALE_RISE per tick (loop_stability.py, cap 4)
        lam = min(lam, last_scales[0] + settings[SCALE_RISE])
    force_world = np.zeros(3)
    moment_world = np.zeros(3)
    for i in range(3):
        for k in range(3):
            force_world[i] += ee_rotation_world[i, k] * lam * wrench[k]
            moment_world[i] += ee_rotation_world[i, k] * lam * wrench[3 + k]
    motion = torques[MOTION]
    add_wrench_torque(jacobian_world, supports[0], ee_position_world, force_world, moment_world, motion)
    # the motion torque's largest joint entry rises at most MOTION_RISE (N m/s) over the
    # step's period (the configured one when unknown) beyond MOTION_RISE_FREE (N m), and
    # falls at once: one scale on the whole vector, ≤ 1 like λ, so the energy bound still
    # holds. Below the free size it is not limited: a rate limit on small torques around an
    # equilibrium is a lag in the spring's loop (a limit cycle where the spring is stiff)
    motion_rise_scale = 1.0
    if last_scales.shape[0] >= 4 and settings[MOTION_RISE] > 0.0:
        peak = 0.0
        for i in range(n):
            peak = max(peak, abs(motion[i]))
        allowed = max(last_scales[3] + settings[MOTION_RISE] * (period_s if period_s > 0.0 else settings[LOOP_PERIOD]),
                      settings[MOTION_RISE_FREE])
        if peak > allowed:
            motion_rise_scale = allowed / peak
            for i in range(n):
                motion[i] *= motion_rise_scale
    # the next tick's rise starts from this torque before the power cap's scale (that
    # scale has its own rate; compounding the two would hold the torque down)
    motion_peak = 0.0
    for i in range(n):
        motion_peak = max(motion_peak, abs(motion[i]))

    # joint limit avoidance, eqs. (23)-(24) (stiffness capped), and the damping in its zones
    max_jla = 0.0
    jla_kappa = np.zeros(n)  # the joint-limit field's normalised stiffness, after its cap
    field_damping = torques[FIELD_DAMPING]
    if settings[JLA_ENABLED] != 0.0:
        stiffness = np.zeros(n)
        stiffness_cap = np.full(n, np.inf)
        table = settings[STIFFNESS_TABLE:STIFFNESS_TABLE + STIFFNESS_TABLE_POINTS]
        if joint_limit_torque_and_stiffness(q, joint_limit_table, settings[JLA_GAIN], settings[JLA_SATURATION],
                                            torques[JOINT_LIMIT], stiffness):
            if caps:
                capped_any = False
                for i in range(n):
                    if stiffness[i] > 0.0:
                        alpha_b = (budget[i] - remaining[i]) * cap_period / inertia[i]
                        stiffness_cap[i] = capped_joint_limit_stiffness(
                            stiffness[i], inertia[i], mass_diagonal[i], settings[JLA_DAMPING_RATIO], alpha_b,
                            alpha_cap, table, alpha_bound, settings[GAIN_MARGIN], cap_period,
                            SPRING_SHARE * stiffness_budget[i])
                        capped_any = capped_any or stiffness_cap[i] < stiffness[i]
                if capped_any:
                    torques[JOINT_LIMIT, :] = 0.0
                    stiffness[:] = 0.0
                    capped_joint_limit_torque_and_stiffness(q, joint_limit_table, settings[JLA_GAIN],
                                                            settings[JLA_SATURATION], stiffness_cap,
                                                            torques[JOINT_LIMIT], stiffness)
            for i in range(n):
                if caps:
                    jla_kappa[i] = stiffness[i] * cap_period * cap_period / inertia[i]
                max_jla = max(max_jla, abs(torques[JOINT_LIMIT, i]))
                if settings[JLA_DAMPING_RATIO] > 0.0 and stiffness[i] > 0.0:
                    gain = min(2.0 * settings[JLA_DAMPING_RATIO] * np.sqrt(stiffness[i] * mass_diagonal[i]),
                               remaining[i])
                    field_damping[i] -= gain * dq[i]
                    remaining[i] -= gain

    # virtual walls, eqs. (16)-(22): every used point, every enabled wall acting on it;
    # their damping and the soft velocity limits share what is left of the budget
    point_distances = np.full(n_points, np.inf)
    n_used = used_points.shape[0]
    positions = np.empty((n_used, 3))
    rotations = np.empty((n_used, 3, 3))
    for u in range(n_used):
        frame = frames[FIRST_POINT_FRAME + u]
        for i in range(3):
            positions[u, i] = frame[i, 3] + frame[i, 0] * point_table[u, 0] + frame[i, 1] * point_table[u, 1] \
                + frame[i, 2] * point_table[u, 2]
            for j in range(3):
                rotations[u, i, j] = frame[i, j]
    distances, pairs = evaluate_wall_field(positions, rotations, point_table[:, 3], wall_acts, wall_table)
    capped_pairs = 0
    if caps:
        capped_pairs = cap_wall_stiffness(pairs, wall_table, jacobian_world, supports, positions, mass_factor, inertia, budget,
                                          remaining, spring_kappa, jla_kappa, stiffness_budget, alpha_cap,
                                          settings[STIFFNESS_TABLE:STIFFNESS_TABLE + STIFFNESS_TABLE_POINTS],
                                          alpha_bound, settings[GAIN_MARGIN], cap_period)
    shared_damping = np.zeros(n)   # walls' and velocity limits' damping torque, before the budget
    shared_gain = np.zeros(n)      # their gain on each joint's own velocity (N m s/rad)
    active_pairs = 0
    braking_pairs = 0
    braking = settings[APPROACH_DECELERATION] > 0.0 and have_cholesky
    row = np.empty(n)
    for u in range(n_used):
        smallest = np.inf
        for w in range(distances.shape[1]):
            smallest = min(smallest, distances[u, w])
            record = pairs[u, w]
            if braking and distances[u, w] < np.inf:
                # the approach braking (field_damping.py): the speed towards the wall beyond
                # what the deceleration can still stop before the saturation distance
                directional_jacobian_row(jacobian_world, supports[1 + u], positions[u],
                                         record[PAIR_NORMAL:PAIR_NORMAL + 3], row)
                approach = 0.0
                for i in range(n):
                    approach -= row[i] * dq[i]
                excess = approach - allowed_approach_speed_m_per_s(record[PAIR_SIGNED], record[PAIR_SATURATION],
                                                                   settings[APPROACH_DECELERATION])
                if excess > 0.0:
                    gain = approach_braking_gain(inverse_quadratic_form(mass_factor, row),
                                                 settings[APPROACH_TIME_CONSTANT])
                    if gain > 0.0:
                        braking_pairs += 1
                        for i in range(n):
                            shared_damping[i] += gain * excess * row[i]
                            shared_gain[i] += gain * row[i] * row[i]
            if record[PAIR_ACTIVE] == 0.0:
                continue
            active_pairs += 1
            for i in range(3):
                force_world[i] = 0.0
                moment_world[i] = 0.0
                for k in range(3):
                    force_world[i] += rotations[u, i, k] * record[PAIR_WRENCH + k]
                    moment_world[i] += rotations[u, i, k] * record[PAIR_WRENCH + 3 + k]
            add_wrench_torque(jacobian_world, supports[1 + u], positions[u], force_world, moment_world,
                              torques[WALL])
            if record[PAIR_DAMPING] > 0.0 and have_cholesky:
                directional_jacobian_row(jacobian_world, supports[1 + u], positions[u],
                                         record[PAIR_NORMAL:PAIR_NORMAL + 3], row)
                coefficient = wall_damping_coefficient(inverse_quadratic_form(mass_factor, row),
                                                       record[PAIR_STIFFNESS], record[PAIR_DAMPING])
                speed = 0.0
                for i in range(n):
                    speed += row[i] * dq[i]
                for i in range(n):
                    shared_damping[i] -= coefficient * speed * row[i]
                    shared_gain[i] += coefficient * row[i] * row[i]
        point_distances[used_points[u]] = smallest
    min_distance = np.inf
    for i in range(n_points):
        min_distance = min(min_distance, point_distances[i])

    # soft velocity limits
    if settings[VELOCITY_LIMITS] != 0.0:
        limit_torque = np.zeros(n)
        add_velocity_limit_damping(dq, velocity_limits[0], velocity_limits[1], limit_torque)
        for i in range(n):
            if limit_torque[i] != 0.0:
                shared_damping[i] += limit_torque[i]
                shared_gain[i] += velocity_limits[1, i]
    shared_scale = 1.0
    for i in range(n):
        if shared_gain[i] > remaining[i]:
            shared_scale = min(shared_scale, remaining[i] / shared_gain[i])
    beta_cap = np.inf
    for i in range(n):
        field_damping[i] += shared_scale * shared_damping[i]
        if caps:
            applied = shrink[i] * shrink[i] * damping[i, i]
            beta_cap = min(beta_cap, (applied + remaining[i] - shared_scale * shared_gain[i]) / applied)

    # damping injection, eqs. (13)-(15), in what the budget leaves for beta
    spring_power = 0.0
    damping_power = 0.0
    for i in range(n):
        spring_power += motion[i] * dq[i]
        damping_power += damping_dq[i] * dq[i]
    beta, capped, motion_scale = inject_damping(spring_power, damping_power, settings[P_MAX], beta_cap)
    rate = settings[POWER_CAP_RATE]
    if last_scales.shape[0] >= 3 and rate > 0.0:
        # β and the motion scale move towards eq. (15)'s values by at most the rate per tick,
        # both ways (loop_stability.py, cap 5); β stays within its stability cap
        beta = min(max(beta, last_scales[2] - rate), last_scales[2] + rate, max(1.0, beta_cap))
        beta = max(beta, 1.0)
        motion_scale = min(max(motion_scale, last_scales[1] - rate), last_scales[1] + rate, 1.0)
        motion_scale = max(motion_scale, 0.0)
    elif limit_rise:
        motion_scale = min(motion_scale, last_scales[1] + settings[SCALE_RISE])
    for i in range(n):
        motion[i] *= motion_scale
        torques[DAMPING, i] = beta * damping_dq[i]

    for i in range(n):
        if settings[COMPENSATE_CORIOLIS] != 0.0:
            torques[CORIOLIS, i] = nonlinear[i] - gravity[i]
        if settings[COMPENSATE_GRAVITY] != 0.0:
            torques[GRAVITY, i] = gravity[i]
        torques[UNSATURATED, i] = (motion[i] - torques[DAMPING, i] - torques[WALL, i] + torques[JOINT_LIMIT, i]
                                   + field_damping[i] + torques[CORIOLIS, i] + torques[GRAVITY, i])
    saturate_torque(torques[UNSATURATED], torque_limits, torques[TORQUE], torques[SATURATED])
    shape_torque_into(torques[UNSATURATED], torques[JOINT_LIMIT], field_damping, torques[WALL], last_task_nm,
                      max_change_nm, torque_limits, torques[COMMAND], torques[TASK], torques[RATE_LIMITED],
                      torques[COMMAND_SATURATED])

    values[E_TOTAL] = kinetic + spring
    values[T_KINETIC] = kinetic
    values[U_SPRING] = spring
    values[LAMBDA] = lam
    values[P_MOTION] = spring_power - damping_power
    values[BETA] = beta
    values[BETA_CAPPED] = 1.0 if capped else 0.0
    values[MIN_WALL_DISTANCE] = min_distance
    values[MAX_JLA_TORQUE] = max_jla
    values[ACTIVE_PAIRS] = active_pairs
    values[SPRING_CAP_SCALE] = spring_cap_scale
    values[MOTION_SCALE] = motion_scale
    values[MOTION_PEAK] = motion_peak
    values[MOTION_RISE_SCALE] = motion_rise_scale
    values[BRAKING_PAIRS] = braking_pairs
    values[CAPPED_WALL_PAIRS] = capped_pairs
    return torques, values, ee, point_distances, pairs


# ---------------------------------------------------------------------------------------
# The two entry points the controller calls: few arguments (each costs the dispatch
# ~0.25 µs, several times that when the caches are cold) and one record out (each
# returned array costs about 1 µs). The constant tables are packed by the controller:
#
# joint table (chain_controller_tick), one row per pinocchio joint (row 0 the universe):
J_PARENT, J_KIND, J_Q_INDEX, J_AXIS, J_PLACEMENT, J_BODY, J_ARMATURE = 0, 1, 2, 3, 6, 22, 35
JOINT_COLUMNS = 36  # parent, kind, q index, axis (3), placement in the parent (4 × 4), body (13), armature
# frame table, one row per frame the tick reads (EE_FRAME, BASE_FRAME, then the points'):
F_JOINT, F_PLACEMENT = 0, 1
FRAME_COLUMNS = 17  # parent joint, placement in it (4 × 4)
# joint rows, each n long: damping (n rows), torque limits, the joint-limit table (3 rows),
# the velocity limits (2 rows), the supports (1 + U rows)
R_DAMPING = 0
# point rows, one per used point: offset in the link (3), radius, the walls acting (W), its index
P_OFFSET, P_RADIUS, P_ACTS = 0, 3, 4
# gravity (world, m/s²) in the settings after the scalar entries, then the table of
# loop_stability.stiffness_bound over α for the loop's delay
GRAVITY_WORLD = SETTINGS
STIFFNESS_TABLE = GRAVITY_WORLD + 3
PACKED_SETTINGS = STIFFNESS_TABLE + STIFFNESS_TABLE_POINTS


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
def _controller_tables(n, joint_rows, point_rows, n_walls):
    """The controller tables of :func:`controller_tick` out of the packed rows."""
    damping = joint_rows[R_DAMPING:R_DAMPING + n]
    torque_limits = joint_rows[n]
    joint_limit_table = joint_rows[n + 1:n + 4]
    velocity_limits = joint_rows[n + 4:n + 6]
    supports = joint_rows[n + 6:]
    n_used = point_rows.shape[0]
    point_table = np.ascontiguousarray(point_rows[:, :P_ACTS])
    wall_acts = np.ascontiguousarray(point_rows[:, P_ACTS:P_ACTS + n_walls])
    used_points = np.empty(n_used, dtype=np.int64)
    for u in range(n_used):
        used_points[u] = int(point_rows[u, P_ACTS + n_walls])
    return damping, torque_limits, joint_limit_table, velocity_limits, supports, point_table, wall_acts, used_points


@kernel
def _packed_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal, stiffness_scale, period_s,
                 last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, joint_rows, point_rows, wall_table,
                 n_points):
    """:func:`controller_tick` on the packed tables, its outputs in one record (:func:`record_layout`)."""
    n = q.shape[0]
    n_walls = wall_table.shape[0]
    damping, torque_limits, joint_limit_table, velocity_limits, supports, point_table, wall_acts, used_points = \
        _controller_tables(n, joint_rows, point_rows, n_walls)
    goal_rotation = np.ascontiguousarray(goal[:, :3])
    goal_position = np.ascontiguousarray(goal[:, 3])
    torques, values, ee, point_distances, pairs = controller_tick(
        q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal_rotation, goal_position, stiffness_scale,
        period_s, last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, damping, torque_limits,
        joint_limit_table, velocity_limits, wall_table, wall_acts, point_table, supports, used_points, n_points)
    n_used = point_rows.shape[0]
    size_torques, size_pairs = TORQUE_ROWS * n, n_used * n_walls * PAIR_COLUMNS
    record = np.empty(size_torques + VALUES + 12 + n_points + size_pairs)
    record[:size_torques] = torques.ravel()
    at = size_torques
    record[at:at + VALUES] = values
    at += VALUES
    record[at:at + 12] = ee.ravel()
    at += 12
    record[at:at + n_points] = point_distances
    at += n_points
    record[at:at + size_pairs] = pairs.ravel()
    return record


@kernel
def pinocchio_controller_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal, stiffness_scale,
                              period_s, last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, joint_rows,
                              point_rows, wall_table, n_points):
    """One tick from the dynamics and frames given (pinocchio's): the record of
    :func:`record_layout`. ``goal`` is [R | p] (3 × 4) in the base frame."""
    return _packed_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal, stiffness_scale, period_s,
                        last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, joint_rows, point_rows,
                        wall_table, n_points)


@kernel
def chain_controller_tick(q, dq, joint_table, frame_table, goal, stiffness_scale, period_s, last_task_nm,
                          max_change_nm, last_scales, co_stiffness_stack, settings, joint_rows, point_rows, wall_table,
                          n_points):
    """One tick with M, J, C q̇ + g, g and the frames computed from the chain tables
    (:mod:`.chain_dynamics`, :mod:`.forward_kinematics`): the record of :func:`record_layout`."""
    n = q.shape[0]
    n_joints = joint_table.shape[0]
    parents = np.empty(n_joints, dtype=np.int64)
    kinds = np.empty(n_joints, dtype=np.int64)
    q_index = np.empty(n_joints, dtype=np.int64)
    axes = np.ascontiguousarray(joint_table[:, J_AXIS:J_AXIS + 3])
    joint_placements = np.empty((n_joints, 4, 4))
    bodies = np.ascontiguousarray(joint_table[:, J_BODY:J_BODY + 13])
    armature = np.zeros(n)
    for j in range(n_joints):
        parents[j] = int(joint_table[j, J_PARENT])
        kinds[j] = int(joint_table[j, J_KIND])
        q_index[j] = int(joint_table[j, J_Q_INDEX])
        for r in range(4):
            for c in range(4):
                joint_placements[j, r, c] = joint_table[j, J_PLACEMENT + 4 * r + c]
        if j > 0:
            armature[q_index[j]] = joint_table[j, J_ARMATURE]
    n_frames = frame_table.shape[0]
    frame_joints = np.empty(n_frames, dtype=np.int64)
    frame_placements = np.empty((n_frames, 4, 4))
    for f in range(n_frames):
        frame_joints[f] = int(frame_table[f, F_JOINT])
        for r in range(4):
            for c in range(4):
                frame_placements[f, r, c] = frame_table[f, F_PLACEMENT + 4 * r + c]
    joints = np.empty((n_joints, 4, 4))
    mass = np.empty((n, n))
    jacobian_world = np.empty((6, n))
    nonlinear = np.empty(n)
    gravity = np.empty(n)
    frames = np.empty((n_frames, 4, 4))
    chain_dynamics(q, dq, parents, kinds, axes, q_index, joint_placements, bodies, armature,
                   settings[GRAVITY_WORLD:GRAVITY_WORLD + 3], joints, mass, jacobian_world, nonlinear, gravity)
    frames_from_joints(joints, frame_joints, frame_placements, frames)
    return _packed_tick(q, dq, mass, jacobian_world, nonlinear, gravity, frames, goal, stiffness_scale, period_s,
                        last_task_nm, max_change_nm, last_scales, co_stiffness_stack, settings, joint_rows, point_rows,
                        wall_table, n_points)
