"""The complete control law of the paper (eq. 2), one tick at a time.

    τ = τ_Motion − τ_Damping − τ_CC + τ_JLA + C(q, q̇) q̇ + g(q)        (2), (3)

* τ_Motion: the spatial spring (eqs. 4–9) with its co-stiffness scaled by λ so the
  stored energy T + λU stays ≤ E_max (eqs. 10–12);
* τ_Damping = β B q̇ with β ≥ 1 capping the motion power at P_max (eqs. 13–15);
* τ_CC: repulsive fields of the virtual walls on every constrained point (16–22);
* τ_JLA: joint limit avoidance (23–24);
* the field damping inside the wall and joint-limit zones (an extension, ζ = 0 turns
  it off: :mod:`.field_damping`);
* Coriolis and gravity compensation, each switchable (the KUKA FRI note, DESIGN §3);

then saturated to the per-joint torque limits. Torques reach the joints only through
Jacobian transposes, so singular configurations are harmless.

Kinematics and dynamics are computed once per tick (:class:`RobotState`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pinocchio as pin

from ..description import resolve_urdf
from .config import ControllerConfig, controller_config_from_parameters, load_controller_config, \
    square_from_values
from .damping_injection import damping_scaling_factor_from_powers, stable_damping_scale
from .energy_scaling import energy_scaling_factor
from .errors import ConfigError, InputError
from .field_damping import joint_limit_damping_torque_nm, velocity_limit_damping_torque_nm, \
    wall_damping_torque_nm
from .joint_limit_field import JointLimitField
from .pose import Pose
from .robot_model import RobotModel
from .robot_state import RobotState
from .saturation import saturate_torque_nm
from .spatial_spring import spring_energy_and_wrench
from .virtual_walls import WallField

ENERGY_LABELS = ("E_total", "T_kinetic", "U_spring", "E_max", "lambda", "P_motion", "P_max", "beta",
                 "min_wall_distance", "max_jla_torque")
"""The ``~/energy`` layout (DESIGN §2.1)."""

# reported as min_wall_distance when no wall is enabled or in reach of any point
NO_WALL_DISTANCE_M = float("inf")


@dataclass(slots=True)
class WallContact:
    """One (wall, point) pair this tick: signed distance, σ and the repulsive force."""

    wall: str
    point: str
    signed_distance_m: float
    sigma: float
    force_world_n: np.ndarray


@dataclass(slots=True)
class ControllerTick:
    """Everything one tick computed (a plain record: slots, not frozen, as it is built
    every tick). Torques in N m, energies in J, powers in W."""

    torque_nm: np.ndarray                 # the command: sum, then saturated
    torque_unsaturated_nm: np.ndarray
    saturated_joints: np.ndarray          # bool mask
    motion_torque_nm: np.ndarray          # τ_Motion (λ-scaled)
    damping_torque_nm: np.ndarray         # τ_Damping = β B q̇
    wall_torque_nm: np.ndarray            # τ_CC (enters eq. 2 with a minus)
    joint_limit_torque_nm: np.ndarray     # τ_JLA
    field_damping_torque_nm: np.ndarray   # damping inside the wall and joint-limit zones and beyond
    #                                       the soft velocity limits (added; an extension to the
    #                                       paper, core/field_damping.py)
    coriolis_torque_nm: np.ndarray        # C(q, q̇) q̇ (zero when not compensated)
    gravity_torque_nm: np.ndarray         # g(q) (zero when not compensated)
    e_total_j: float                      # T + U before scaling
    t_kinetic_j: float
    u_spring_j: float                     # unscaled U
    e_max_j: float
    lam: float
    p_motion_w: float
    p_max_w: float
    beta: float
    beta_capped: bool                     # β held below eq. (15)'s value for digital stability
    min_wall_distance_m: float
    max_jla_torque_nm: float
    ee_pose: Pose
    wall_contacts: tuple[WallContact, ...]
    stiffness_scale: float
    point_distances_m: np.ndarray         # per constrained point (config order): smallest signed
    #                                       distance to an enabled wall, inf when none acts on it

    @property
    def stored_energy_j(self) -> float:
        """T + λ U: the energy actually stored, the quantity kept ≤ E_max."""
        return self.t_kinetic_j + self.lam * self.u_spring_j

    @property
    def energy(self) -> np.ndarray:
        """The ``~/energy`` vector in the order of :data:`ENERGY_LABELS`."""
        return np.array([self.e_total_j, self.t_kinetic_j, self.u_spring_j, self.e_max_j, self.lam,
                         self.p_motion_w, self.p_max_w, self.beta, self.min_wall_distance_m,
                         self.max_jla_torque_nm])



class EnergyAwareController:
    """The paper's controller for any URDF arm (see module docstring).

    Build with :meth:`from_yaml` (a ROS 2 parameter file) or :meth:`from_parameters`;
    call :meth:`compute` once per tick.
    """

    def __init__(self, config: ControllerConfig, robot: RobotModel | None = None):
        if robot is None:
            try:
                urdf = resolve_urdf(config.robot_description_file)
            except FileNotFoundError as exc:
                raise ConfigError(str(exc)) from exc
            robot = RobotModel.from_urdf(urdf, config.locked_joints)
            if config.payload_mass_kg > 0.0:
                robot = robot.with_payload(config.ee_frame, config.payload_mass_kg, config.payload_com_in_ee_m)
        self.config = config
        self.robot = robot
        self._data = robot.model.createData()
        n = robot.nq
        joint_names = config.joint_names or robot.joint_names
        if tuple(joint_names) != robot.joint_names:
            if sorted(joint_names) != sorted(robot.joint_names):
                raise ConfigError(f"joint_names {list(joint_names)} do not match the model's movable joints "
                                  f"{list(robot.joint_names)}")
            raise ConfigError(f"joint_names {list(joint_names)} must list the model's joints in model order "
                              f"{list(robot.joint_names)}")
        self.joint_names = tuple(joint_names)
        self.n_joints = n
        self._zeros = np.zeros(n)
        self._zeros.setflags(write=False)  # shared by every tick for the terms that are off
        self._base_frame_id = robot.frame_id(config.base_frame)
        self._ee_frame_id = robot.frame_id(config.ee_frame)
        self._co_stiffness = config.stiffness.co_stiffnesses()
        damping = square_from_values(config.damping_values, n, "damping_nms_per_rad")
        if not np.allclose(damping, damping.T):
            raise ConfigError(f"damping_nms_per_rad must be symmetric, got {damping.tolist()}")
        if float(np.linalg.eigvalsh(damping).min()) <= 0.0:
            raise ConfigError(f"damping_nms_per_rad must be positive definite, got {damping.tolist()}")
        self.damping_nms_per_rad = damping
        self._damping_diagonal = np.maximum(np.diag(damping), 1e-12)
        if config.torque_limits_nm:
            limits = np.asarray(config.torque_limits_nm, dtype=float)
            if limits.shape != (n,) or np.any(limits <= 0.0):
                raise ConfigError(f"torque_limits_nm needs {n} positive values, got {list(config.torque_limits_nm)}")
        else:
            limits = robot.limits.effort_nm.copy()
            if np.any(limits <= 0.0):
                raise ConfigError(f"the URDF gives non-positive effort limits {limits.tolist()}: set torque_limits_nm")
        self.torque_limits_nm = limits
        velocity = robot.limits.velocity_rad_per_s
        if config.velocity_limit_fraction > 0.0 and config.velocity_limit_gain_nms_per_rad > 0.0 \
                and np.all(velocity > 0.0) and np.all(np.isfinite(velocity)):
            self._soft_velocity_limit = config.velocity_limit_fraction * velocity
            self._velocity_gain = np.full(n, config.velocity_limit_gain_nms_per_rad)
        else:
            self._soft_velocity_limit = None  # off, or the URDF gives no velocity limits
        jl = config.joint_limits
        lower = self._joint_vector(jl.lower_rad, robot.limits.lower_rad, "joint_limits.lower_rad")
        upper = self._joint_vector(jl.upper_rad, robot.limits.upper_rad, "joint_limits.upper_rad")
        activation = np.asarray(jl.activation_distance_rad, dtype=float)
        if activation.size not in (1, n):
            raise ConfigError(f"joint_limits.activation_distance_rad needs 1 or {n} values, got {activation.size}")
        self.joint_limit_field = JointLimitField(lower, upper, np.broadcast_to(activation, (n,)).copy(),
                                                 jl.gain, jl.saturation_distance_rad)
        self.points = config.points
        self._point_frame_ids = [robot.frame_id(pt.link) for pt in config.points]
        self.walls = config.walls
        self.wall_field = WallField(config.walls, [pt.name for pt in config.points],
                                    [pt.radius_m for pt in config.points])
        self._used_points = self.wall_field.used_points
        self._point_has_offset = [bool(pt.offset_in_link_m.any()) for pt in config.points]
        base_frame = robot.model.frames[self._base_frame_id]
        self._base_is_world = bool(base_frame.parentJoint == 0 and base_frame.placement.isIdentity())

    def _joint_vector(self, values, default: np.ndarray, name: str) -> np.ndarray:
        if not values:
            return default.copy()
        array = np.asarray(values, dtype=float)
        if array.shape != (self.n_joints,):
            raise ConfigError(f"{name} needs {self.n_joints} values, got {len(values)}")
        return array

    # -- construction helpers ----------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path: str | Path, node_name: str = "controller",
                  overrides: Mapping | None = None) -> "EnergyAwareController":
        """Build from a ROS 2 parameter file (``/**/controller: ros__parameters: ...``)."""
        return cls(load_controller_config(path, node_name, overrides))

    @classmethod
    def from_parameters(cls, parameters: Mapping) -> "EnergyAwareController":
        return cls(controller_config_from_parameters(parameters))

    # -- queries ------------------------------------------------------------------------------
    def ee_pose(self, q_rad) -> Pose:
        """Forward kinematics of the end-effector frame, in the base frame."""
        q = self.checked_joint_vector(q_rad, "joint positions q")
        data = self.robot.model.createData()
        pin.framesForwardKinematics(self.robot.model, data, q)
        relative = data.oMf[self._base_frame_id].actInv(data.oMf[self._ee_frame_id])
        return Pose(np.array(relative.translation), np.array(relative.rotation))

    def checked_joint_vector(self, values, name: str) -> np.ndarray:
        """``values`` as a float array of one finite value per joint. Raises InputError."""
        array = np.asarray(values, dtype=float)
        if array.shape != (self.n_joints,):
            raise InputError(f"{name} must have {self.n_joints} values, got shape {array.shape}")
        if not np.isfinite(array).all():
            raise InputError(f"{name} must be finite, got {array.tolist()}")
        return array

    # -- the tick -----------------------------------------------------------------------------
    def compute(self, q_rad, dq_rad_per_s, goal: Pose, stiffness_scale: float = 1.0) -> ControllerTick:
        """One tick of eq. (2) for joint positions/velocities and a goal pose in the base frame.

        ``stiffness_scale`` ∈ [0, 1] multiplies the spring stiffness (a ramp on activation).

        Raises:
            InputError: wrong sizes or non-finite q, q̇ (the goal is a validated :class:`Pose`).
        """
        q = self.checked_joint_vector(q_rad, "joint positions q")
        dq = self.checked_joint_vector(dq_rad_per_s, "joint velocities dq")
        if not (0.0 <= stiffness_scale <= 1.0):
            raise InputError(f"stiffness_scale must be in [0, 1], got {stiffness_scale!r}")
        return self.compute_checked(q, dq, goal, stiffness_scale)

    def compute_checked(self, q: np.ndarray, dq: np.ndarray, goal: Pose, stiffness_scale: float,
                        control_period_s: float | None = None) -> ControllerTick:
        """:meth:`compute` for inputs already validated (float arrays of n finite values,
        scale in [0, 1]): the control loop's hot path. With ``control_period_s`` the
        damping scale β is capped for digital stability (:mod:`.damping_injection`)."""
        state = RobotState(self.robot.model, self._data, q, dq)
        ee_rotation, ee_position = self._ee_in_base(state)

        # spatial spring, eqs. (4)-(7), (11): H^d_7 = (H^0_d)^-1 H^0_7 (all in the base frame)
        goal_rotation_t = goal.rotation.T
        rotation_ee_in_desired = goal_rotation_t @ ee_rotation
        position_ee_in_desired = goal_rotation_t @ (ee_position - goal.position_m)
        g = self._co_stiffness if stiffness_scale == 1.0 else self._co_stiffness.scaled(stiffness_scale)
        u_spring, wrench_ee = spring_energy_and_wrench(g, rotation_ee_in_desired, position_ee_in_desired)
        u_spring = max(u_spring, 0.0)  # ≥ 0 analytically; clip round-off at the goal
        t_kinetic = state.kinetic_energy_j
        e_max = self.config.energy_limit_j
        lam = energy_scaling_factor(t_kinetic, u_spring, e_max)
        motion = state.frame_jacobian_in_frame(self._ee_frame_id).T @ (lam * wrench_ee)

        # damping injection, eqs. (13)-(15)
        p_max = self.config.power_limit_w
        damping_dq = self.damping_nms_per_rad @ dq
        spring_power = float(motion @ dq)
        damping_power = float(damping_dq @ dq)
        p_motion = spring_power - damping_power
        beta = damping_scaling_factor_from_powers(spring_power, damping_power, p_max)
        beta_capped = False
        if beta > 1.0 and control_period_s is not None and control_period_s > 0.0:
            stable = max(1.0, stable_damping_scale(state.mass_diagonal, self._damping_diagonal, control_period_s))
            if beta > stable:
                # damping cannot rise further stably: scale the motion torque down instead,
                # so that the power still equals P_max (τ_Mᵀq̇ s − β q̇ᵀBq̇ = P_max)
                beta, beta_capped = stable, True
                motion = motion * min(1.0, max(0.0, (p_max + beta * damping_power) / spring_power))
        damping = beta * damping_dq

        # virtual walls, eqs. (16)-(22): every constrained point, every enabled wall
        wall_torque, point_distances, contacts, field_damping = self._wall_torque(state, dq)
        min_distance = float(point_distances.min()) if point_distances.size else NO_WALL_DISTANCE_M

        # joint limit avoidance, eqs. (23)-(24)
        jla = self.joint_limit_field.active_torque_nm(q) if self.config.joint_limits.enabled else None

        total = motion - damping
        if jla is not None:
            total += jla
            max_jla = float(np.abs(jla).max())
            ratio = self.config.joint_limits.damping_ratio
            if ratio > 0.0:
                jla_damping = joint_limit_damping_torque_nm(self.joint_limit_field.stiffness_nm_per_rad(q),
                                                            state.mass_diagonal, dq, ratio)
                field_damping = jla_damping if field_damping is None else field_damping + jla_damping
        else:
            jla, max_jla = self._zeros, 0.0
        if wall_torque is not None:
            total -= wall_torque
        else:
            wall_torque = self._zeros
        if self._soft_velocity_limit is not None:
            gain = self._velocity_gain
            if control_period_s is not None and control_period_s > 0.0:
                gain = np.minimum(gain, state.mass_diagonal / control_period_s)
            velocity_damping = velocity_limit_damping_torque_nm(dq, self._soft_velocity_limit, gain)
            if velocity_damping is not None:
                field_damping = velocity_damping if field_damping is None else field_damping + velocity_damping
        if field_damping is not None:
            total += field_damping
        else:
            field_damping = self._zeros
        coriolis = state.coriolis_nm if self.config.compensate_coriolis else self._zeros
        gravity = state.gravity_nm if self.config.compensate_gravity else self._zeros
        total += coriolis
        total += gravity
        torque, saturated = saturate_torque_nm(total, self.torque_limits_nm)
        return ControllerTick(
            torque_nm=torque, torque_unsaturated_nm=total, saturated_joints=saturated,
            motion_torque_nm=motion, damping_torque_nm=damping, wall_torque_nm=wall_torque,
            joint_limit_torque_nm=jla, field_damping_torque_nm=field_damping, coriolis_torque_nm=coriolis, gravity_torque_nm=gravity,
            e_total_j=t_kinetic + u_spring, t_kinetic_j=t_kinetic, u_spring_j=u_spring, e_max_j=e_max,
            lam=lam, p_motion_w=p_motion, p_max_w=p_max, beta=beta, beta_capped=beta_capped,
            min_wall_distance_m=min_distance, max_jla_torque_nm=max_jla,
            ee_pose=Pose.trusted(ee_position, ee_rotation), wall_contacts=contacts,
            stiffness_scale=stiffness_scale, point_distances_m=point_distances,
        )

    def _ee_in_base(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """(R, p) of the end-effector in the base frame."""
        rotation = state.frame_rotation(self._ee_frame_id)
        position = state.frame_translation(self._ee_frame_id)
        if self._base_is_world:
            return rotation, position
        base_rotation_t = state.frame_rotation(self._base_frame_id).T
        return (base_rotation_t @ rotation,
                base_rotation_t @ (position - state.frame_translation(self._base_frame_id)))

    def _wall_torque(self, state: RobotState, dq: np.ndarray):
        """(τ_CC or None when no field is active, per-point smallest signed distances, contacts,
        the walls' field damping torque or None)."""
        point_distances = np.full(len(self.points), np.inf)
        used = self._used_points
        if not used.size:
            return None, point_distances, (), None
        frame_ids = self._point_frame_ids
        positions = np.array([state.frame_translation(frame_ids[i]) for i in used])
        for row, i in enumerate(used):
            if self._point_has_offset[i]:
                positions[row] += state.frame_rotation(frame_ids[i]) @ self.points[i].offset_in_link_m
        distances, pushes = self.wall_field.evaluate(positions, lambda i: state.frame_rotation(frame_ids[i]))
        point_distances[used] = distances
        if not pushes:
            return None, point_distances, (), None
        # sum the wrenches per point, then one Jacobian transpose per point (eq. 22)
        wrench_per_point: dict[int, np.ndarray] = {}
        for push in pushes:
            i = push.point_index
            wrench_per_point[i] = wrench_per_point[i] + push.wrench_in_point if i in wrench_per_point \
                else push.wrench_in_point
        wall_torque = np.zeros(self.n_joints)
        jacobians = {}
        for i, wrench in wrench_per_point.items():
            jacobians[i] = state.point_jacobian_in_link(frame_ids[i], self.points[i].offset_in_link_m)
            wall_torque += jacobians[i].T @ wrench
        damping = None
        for push in pushes:
            if push.damping_ratio <= 0.0:
                continue
            i = push.point_index
            jacobian_world = state.frame_rotation(frame_ids[i]) @ jacobians[i][:3]
            term = wall_damping_torque_nm(jacobian_world, push.normal_world, push.stiffness_n_per_m,
                                          state.inverse_mass_matrix, dq, push.damping_ratio)
            damping = term if damping is None else damping + term
        contacts = tuple(WallContact(p.wall, p.point, p.signed_distance_m, p.sigma,
                                     state.frame_rotation(frame_ids[p.point_index]) @ -p.wrench_in_point[:3])
                         for p in pushes)
        return wall_torque, point_distances, contacts, damping
