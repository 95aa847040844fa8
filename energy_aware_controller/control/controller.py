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

A tick is one compiled call (:func:`.tick_kernel.chain_controller_tick`): the chain's
kinematics and dynamics (:mod:`..model.chain_dynamics`, checked against pinocchio), eq. (2)
and the control loop's torque shaping. ``dynamics="pinocchio"``, and any model with
joints the chain tables do not cover, reads M, J, C q̇ + g, g and the frames from
pinocchio instead (:class:`RobotState`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pinocchio as pin

from ..config.controller_config import ControllerConfig, controller_config_from_parameters, load_controller_config, \
    square_from_values
from . import tick_kernel as k
from ..errors import ConfigError, InputError
from ..model.chain_dynamics import ChainDynamics
from ..model.forward_kinematics import FramePlacements
from .joint_limit_field import JointLimitField
from ..model.pose import Pose
from ..model.robot_model import RobotModel
from ..model.robot_state import RobotState, support_mask
from .saturation import all_finite
from .tick_inputs import (JointTables, PointTables, kernel_array, pack_chain, pack_joint_rows, pack_point_rows,
                          pack_settings, tick_settings)
from .tick_kernel import chain_controller_tick, pinocchio_controller_tick, record_layout
from .virtual_walls import WallField
from .wall_pairs import PAIR_COLUMNS, PAIR_FORCE_WORLD, PAIR_SIGMA, PAIR_SIGNED

ENERGY_LABELS = ("E_total", "T_kinetic", "U_spring", "E_max", "lambda", "P_motion", "P_max", "beta",
                 "min_wall_distance", "max_jla_torque")
"""The ``~/energy`` layout (DESIGN §2.1)."""

# reported as min_wall_distance when no wall is enabled or in reach of any point
NO_WALL_DISTANCE_M = float("inf")

DYNAMICS_SOURCES = ("auto", "pinocchio")
_NO_LAST_TASK = np.zeros(0)  # no rate limit


@dataclass(frozen=True, slots=True)
class RecordLayout:
    """Where a tick's outputs sit in the kernel's record (:func:`.tick_kernel.record_layout`)."""

    n: int
    n_used: int
    n_walls: int
    values: int
    ee: int
    distances: int
    pairs: int
    end: int

    @classmethod
    def of(cls, n: int, n_points: int, n_used: int, n_walls: int) -> "RecordLayout":
        _, values, ee, distances, pairs, end = record_layout(n, n_points, n_used, n_walls)
        return cls(n, n_used, n_walls, values, ee, distances, pairs, end)


@dataclass(slots=True)
class WallContact:
    """One (wall, point) pair this tick: signed distance, σ and the repulsive force."""

    wall: str
    point: str
    signed_distance_m: float
    sigma: float
    force_world_n: np.ndarray


class ControllerTick:
    """Everything one tick computed: a view of the kernel's outputs, each quantity read
    when asked for (a tick that only sends its torque builds nothing). Torques in N m,
    energies in J, powers in W; the arrays are views of the kernel's own output arrays,
    new for every tick.

    Torques: ``torque_nm`` (the command: sum, then saturated), ``torque_unsaturated_nm``,
    ``saturated_joints`` (bool mask), ``motion_torque_nm`` (τ_Motion, λ-scaled),
    ``damping_torque_nm`` (τ_Damping = β B q̇), ``wall_torque_nm`` (τ_CC, enters eq. 2
    with a minus), ``joint_limit_torque_nm`` (τ_JLA), ``field_damping_torque_nm``
    (damping inside the wall and joint-limit zones and beyond the soft velocity limits;
    an extension to the paper, control/field_damping.py), ``coriolis_torque_nm`` (C(q, q̇) q̇,
    zero when not compensated), ``gravity_torque_nm`` (g(q), zero when not compensated).

    Scalars: ``e_total_j`` (T + U before scaling), ``t_kinetic_j``, ``u_spring_j``
    (unscaled U), ``e_max_j``, ``lam``, ``p_motion_w``, ``p_max_w``, ``beta``,
    ``beta_capped`` (β held below eq. (15)'s value for digital stability),
    ``min_wall_distance_m``, ``max_jla_torque_nm``, ``stiffness_scale``.

    The control loop's shaping of the same tick: ``command_nm`` (what the loop sends:
    the task part rate-limited, plus the fields, then saturated; equal to ``torque_nm``
    when there is no rate limit), ``task_nm`` (its rate-limited task part),
    ``rate_limited_joints`` and ``command_saturated_joints`` (bool masks).

    Also ``ee_pose`` (base frame), ``point_distances_m`` (per constrained point, config
    order: smallest signed distance to an enabled wall, inf when none acts on it) and
    ``wall_contacts``.
    """

    __slots__ = ("_record", "_layout", "_torques", "_values", "contact_names", "e_max_j", "p_max_w",
                 "stiffness_scale", "_contacts", "_pose")

    def __init__(self, record: np.ndarray, layout: "RecordLayout", contact_names: tuple, e_max_j: float,
                 p_max_w: float, stiffness_scale: float):
        self._record, self._layout = record, layout  # the kernel's record (tick_kernel.record_layout)
        self._torques = record[:layout.values].reshape(k.TORQUE_ROWS, layout.n)
        self._values = record[layout.values:layout.ee]
        self.contact_names = contact_names  # (wall names, names of the points in the pair table)
        self.e_max_j, self.p_max_w, self.stiffness_scale = e_max_j, p_max_w, stiffness_scale
        self._contacts = None
        self._pose = None

    # torques (rows of the kernel's torque table)
    torque_nm = property(lambda self: self._torques[k.TORQUE])
    torque_unsaturated_nm = property(lambda self: self._torques[k.UNSATURATED])
    saturated_joints = property(lambda self: self._torques[k.SATURATED] != 0.0)
    motion_torque_nm = property(lambda self: self._torques[k.MOTION])
    damping_torque_nm = property(lambda self: self._torques[k.DAMPING])
    wall_torque_nm = property(lambda self: self._torques[k.WALL])
    joint_limit_torque_nm = property(lambda self: self._torques[k.JOINT_LIMIT])
    field_damping_torque_nm = property(lambda self: self._torques[k.FIELD_DAMPING])
    coriolis_torque_nm = property(lambda self: self._torques[k.CORIOLIS])
    gravity_torque_nm = property(lambda self: self._torques[k.GRAVITY])
    command_nm = property(lambda self: self._torques[k.COMMAND])
    task_nm = property(lambda self: self._torques[k.TASK])
    rate_limited_joints = property(lambda self: self._torques[k.RATE_LIMITED] != 0.0)
    command_saturated_joints = property(lambda self: self._torques[k.COMMAND_SATURATED] != 0.0)
    # scalars (entries of the kernel's value table)
    e_total_j = property(lambda self: float(self._values[k.E_TOTAL]))
    t_kinetic_j = property(lambda self: float(self._values[k.T_KINETIC]))
    u_spring_j = property(lambda self: float(self._values[k.U_SPRING]))
    lam = property(lambda self: float(self._values[k.LAMBDA]))
    p_motion_w = property(lambda self: float(self._values[k.P_MOTION]))
    beta = property(lambda self: float(self._values[k.BETA]))
    beta_capped = property(lambda self: bool(self._values[k.BETA_CAPPED] != 0.0))
    min_wall_distance_m = property(lambda self: float(self._values[k.MIN_WALL_DISTANCE]))
    max_jla_torque_nm = property(lambda self: float(self._values[k.MAX_JLA_TORQUE]))
    motion_scale = property(lambda self: float(self._values[k.MOTION_SCALE]),
                            doc="the factor on the motion torque that keeps the power at P_max (1: none)")
    motion_peak_nm = property(lambda self: float(self._values[k.MOTION_PEAK]),
                              doc="the largest joint entry of the motion torque before the power cap's scale")
    motion_rise_scale = property(lambda self: float(self._values[k.MOTION_RISE_SCALE]),
                                 doc="the factor on the motion torque from its rise limit (1: none)")
    braking_pairs = property(lambda self: int(self._values[k.BRAKING_PAIRS]),
                             doc="(point, wall) pairs whose approach braking acts (field_damping.py)")
    capped_wall_pairs = property(lambda self: int(self._values[k.CAPPED_WALL_PAIRS]),
                                 doc="active (point, wall) pairs whose push stiffness the loop's stability "
                                     "cap reduced (loop_stability.py, cap 6)")
    spring_stability_scale = property(lambda self: float(self._values[k.SPRING_CAP_SCALE]),
                                      doc="the spring's stiffness scale from the loop's stability cap (1: none)")

    @property
    def ee_pose(self) -> Pose:
        if self._pose is None:
            layout = self._layout
            ee = self._record[layout.ee:layout.distances].reshape(3, 4)
            self._pose = Pose.trusted(ee[:, 3], ee[:, :3])
        return self._pose

    @property
    def point_distances_m(self) -> np.ndarray:
        return self._record[self._layout.distances:self._layout.pairs]

    @property
    def contact_table(self) -> np.ndarray | None:
        """The kernel's (point, wall) pair table (wall_pairs.PAIR_*), None when no pair acts."""
        if not self._values[k.ACTIVE_PAIRS]:
            return None
        layout = self._layout
        return self._record[layout.pairs:layout.end].reshape(layout.n_used, layout.n_walls, PAIR_COLUMNS)

    @property
    def wall_contacts(self) -> tuple[WallContact, ...]:
        """The (wall, point) pairs whose field acts this tick: built from the pair table
        when first asked for, then kept."""
        if self._contacts is None:
            table = self.contact_table
            if table is None or not table.size:
                self._contacts = ()
            else:
                walls, names = self.contact_names
                self._contacts = tuple(
                    WallContact(walls[w], names[u], float(table[u, w, PAIR_SIGNED]), float(table[u, w, PAIR_SIGMA]),
                                table[u, w, PAIR_FORCE_WORLD:PAIR_FORCE_WORLD + 3])
                    for u, w in zip(*np.nonzero(table[:, :, 0])))
        return self._contacts

    @property
    def stored_energy_j(self) -> float:
        """T + λ U: the energy actually stored, the quantity kept ≤ E_max."""
        return self.t_kinetic_j + self.lam * self.u_spring_j

    @property
    def energy(self) -> np.ndarray:
        """The ``~/energy`` vector in the order of :data:`ENERGY_LABELS`."""
        v = self._values
        return np.array([v[k.E_TOTAL], v[k.T_KINETIC], v[k.U_SPRING], self.e_max_j, v[k.LAMBDA], v[k.P_MOTION],
                         self.p_max_w, v[k.BETA], v[k.MIN_WALL_DISTANCE], v[k.MAX_JLA_TORQUE]], dtype=float)

    def __repr__(self) -> str:
        return (f"ControllerTick(torque_nm={self.torque_nm.tolist()}, e_total_j={self.e_total_j}, lam={self.lam}, "
                f"beta={self.beta}, min_wall_distance_m={self.min_wall_distance_m})")


def urdf_file(config: ControllerConfig, urdf_path: str | Path | None = None) -> Path:
    """The URDF file the controller's model is built from: ``urdf_path`` when given, else
    ``config.robot_description_file``.

    Raises:
        ConfigError: neither names a file (an empty ``robot_description_file`` means the
            packaged iiwa 7, whose path the caller resolves), naming the path.
    """
    path = urdf_path if urdf_path is not None else config.robot_description_file
    if str(path) == "":
        raise ConfigError("no URDF given: robot_description_file is empty and no urdf_path was passed (the "
                          "packaged iiwa 7: energy_aware_controller.description.resolve_urdf(''))")
    resolved = Path(path).expanduser()
    if not resolved.is_file():
        raise ConfigError(f"robot description file not found: {str(path)!r}")
    return resolved


class EnergyAwareController:
    """The paper's controller for any URDF arm (see module docstring).

    Build with :meth:`from_yaml` (a ROS 2 parameter file) or :meth:`from_parameters`;
    call :meth:`compute` once per tick. ``dynamics``: "auto" (the compiled chain
    dynamics when the model's joints allow, else pinocchio) or "pinocchio".

    The model is ``robot`` when given (it already carries the locked joints, payload and
    rotor inertia), else built from the URDF file ``urdf_path``, or from
    ``config.robot_description_file`` when no ``urdf_path`` is given. The core does not
    locate packaged files: the caller passes the path (the packaged iiwa 7 is
    ``energy_aware_controller.description.resolve_urdf("")``).
    """

    def __init__(self, config: ControllerConfig, robot: RobotModel | None = None, dynamics: str = "auto",
                 urdf_path: str | Path | None = None):
        if dynamics not in DYNAMICS_SOURCES:
            raise ConfigError(f"dynamics must be one of {DYNAMICS_SOURCES}, got {dynamics!r}")
        if robot is None:
            robot = RobotModel.from_urdf(urdf_file(config, urdf_path), config.locked_joints)
            if config.payload_mass_kg > 0.0:
                robot = robot.with_payload(config.ee_frame, config.payload_mass_kg, config.payload_com_in_ee_m)
            robot = robot.with_rotor_inertia(config.rotor_inertia_kgm2)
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
        self._base_frame_id = robot.frame_id(config.base_frame)
        self._ee_frame_id = robot.frame_id(config.ee_frame)
        self._co_stiffness = config.stiffness.co_stiffnesses()
        damping = square_from_values(config.damping_values, n, "damping_nms_per_rad")
        if not np.allclose(damping, damping.T):
            raise ConfigError(f"damping_nms_per_rad must be symmetric, got {damping.tolist()}")
        if float(np.linalg.eigvalsh(damping).min()) <= 0.0:
            raise ConfigError(f"damping_nms_per_rad must be positive definite, got {damping.tolist()}")
        self.damping_nms_per_rad = np.ascontiguousarray(damping, dtype=float)
        if config.torque_limits_nm:
            limits = np.asarray(config.torque_limits_nm, dtype=float)
            if limits.shape != (n,) or np.any(limits <= 0.0):
                raise ConfigError(f"torque_limits_nm needs {n} positive values, got {list(config.torque_limits_nm)}")
        else:
            limits = robot.limits.effort_nm.copy()
            if np.any(limits <= 0.0):
                raise ConfigError(f"the URDF gives non-positive effort limits {limits.tolist()}: set torque_limits_nm")
        self.torque_limits_nm = np.ascontiguousarray(limits, dtype=float)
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
        base_frame = robot.model.frames[self._base_frame_id]
        self._base_is_world = bool(base_frame.parentJoint == 0 and base_frame.placement.isIdentity())
        self._build_kernel_tables(dynamics)
        # compile (or load from the cache) before the first real tick; after that a call with
        # other argument types is an error, never a compilation of many seconds mid-motion
        rest = np.clip(np.zeros(n), self.joint_limit_field.lower_rad, self.joint_limit_field.upper_rad)
        warm = self.compute_checked(rest, np.zeros(n), self.ee_pose(rest), 1.0, 0.001)
        self.compute_checked(rest, np.zeros(n), self.ee_pose(rest), 1.0, 0.001, warm.task_nm, 1.0, np.ones(2))
        (chain_controller_tick if self.dynamics_compiled else pinocchio_controller_tick).disable_compile()

    def _build_kernel_tables(self, dynamics: str) -> None:
        """The constant inputs of the tick's entry points: the named tables of
        :mod:`.tick_inputs`, packed as it lays them out."""
        model, config = self.robot.model, self.config
        used = self.wall_field.used_points
        self._frame_ids = [self._ee_frame_id, self._base_frame_id] + [self._point_frame_ids[i] for i in used]
        self._frames = np.empty((len(self._frame_ids), 4, 4))
        placements = FramePlacements(model, self._frame_ids)
        chain = ChainDynamics(model, placements)
        self.dynamics_compiled = dynamics == "auto" and chain.compiled
        self._chain_tables = pack_chain(placements, chain)
        self._gravity_world = chain.gravity_world
        self._settings = tick_settings(config, joint_limit_gain=self.joint_limit_field.gain_omega,
                                       joint_limit_saturation_rad=self.joint_limit_field.saturation_distance_rad,
                                       velocity_limits_enabled=self._soft_velocity_limit is not None,
                                       base_is_world=self._base_is_world,
                                       has_coupling=self._co_stiffness.has_coupling)
        self.spring_stiffness_maxima = (self._settings.spring_translational_max_n_per_m,
                                        self._settings.spring_rotational_max_nm_per_rad)
        """The largest eigenvalues of K_t (N/m) and K_r (N m/rad)."""
        n, n_used, n_walls = self.n_joints, len(used), len(self.wall_field.walls)
        velocity_off = self._soft_velocity_limit is None
        joints = JointTables(
            damping_nms_per_rad=self.damping_nms_per_rad, torque_limits_nm=self.torque_limits_nm,
            joint_limits=self.joint_limit_field.table,
            soft_velocity_limit_rad_per_s=np.zeros(n) if velocity_off else self._soft_velocity_limit,
            velocity_limit_gain_nms_per_rad=np.zeros(n) if velocity_off else self._velocity_gain,
            ee_support=support_mask(model, self._ee_frame_id),
            point_supports=np.array([support_mask(model, self._point_frame_ids[i]) for i in used],
                                    dtype=float).reshape(n_used, n))
        points = PointTables(
            offsets_in_link_m=np.array([self.points[i].offset_in_link_m for i in used], dtype=float),
            radii_m=np.array([self.points[i].radius_m for i in used], dtype=float),
            wall_acts=self.wall_field.acts, indices=used, count=len(self.points))
        self._constant_inputs = [kernel_array(self._co_stiffness.stack), self._packed_settings(),
                                 pack_joint_rows(joints), pack_point_rows(points), kernel_array(self.wall_field.table),
                                 len(self.points)]
        self._record_layout = RecordLayout.of(n, len(self.points), n_used, n_walls)
        self._contact_names = ([w.name for w in self.wall_field.walls], [self.points[i].name for i in used])

    def _joint_vector(self, values, default: np.ndarray, name: str) -> np.ndarray:
        if not values:
            return default.copy()
        array = np.asarray(values, dtype=float)
        if array.shape != (self.n_joints,):
            raise ConfigError(f"{name} needs {self.n_joints} values, got {len(values)}")
        return array

    # -- construction helpers ----------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path: str | Path, node_name: str = "controller", overrides: Mapping | None = None,
                  urdf_path: str | Path | None = None) -> "EnergyAwareController":
        """Build from a ROS 2 parameter file (``/**/controller: ros__parameters: ...``);
        ``urdf_path`` as for the constructor."""
        return cls(load_controller_config(path, node_name, overrides), urdf_path=urdf_path)

    @classmethod
    def from_parameters(cls, parameters: Mapping, urdf_path: str | Path | None = None) -> "EnergyAwareController":
        return cls(controller_config_from_parameters(parameters), urdf_path=urdf_path)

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
        # one exact sum: finite unless a value is inf/NaN (huge finite values raise
        # OverflowError, inf and -inf ValueError, not a warning; the per-value check decides)
        try:
            total = math.fsum(array)
        except (OverflowError, ValueError):
            total = math.inf
        if not math.isfinite(total) and not all_finite(array):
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

    def assume_loop_period(self, period_s: float) -> float:
        """Make the stability caps assume the longer of ``loop_period_s`` and ``period_s``
        from the next tick on (:mod:`.loop_period`: states that come further apart than
        configured). Returns the period now assumed (s)."""
        period_s = float(period_s)
        assumed = max(period_s, self.config.loop_period_s) if np.isfinite(period_s) else self.config.loop_period_s
        self._settings = self._settings._replace(loop_period_s=float(assumed))
        self._constant_inputs[1] = self._packed_settings()
        return assumed

    def _packed_settings(self) -> np.ndarray:
        return pack_settings(self._settings, self.config.loop_delay_ticks, self._gravity_world)

    @property
    def assumed_loop_period_s(self) -> float:
        """The period the stability caps assume (s): ``loop_period_s`` unless
        :meth:`assume_loop_period` set a longer one."""
        return self._settings.loop_period_s

    def compute_checked(self, q: np.ndarray, dq: np.ndarray, goal: Pose, stiffness_scale: float,
                        control_period_s: float | None = None, last_task_nm: np.ndarray = _NO_LAST_TASK,
                        max_change_nm: float = 0.0, last_scales: np.ndarray = _NO_LAST_TASK) -> ControllerTick:
        """:meth:`compute` for inputs already validated (float arrays of n finite values,
        scale in [0, 1]): the control loop's hot path. ``control_period_s`` is the measured
        step since the last tick (None: unknown); only the goal torque's rise limit uses it —
        the stability caps use :attr:`assumed_loop_period_s` (:mod:`.loop_stability`).
        ``last_task_nm`` (the last tick's ``task_nm``) and ``max_change_nm`` (> 0) rate-limit
        the task part of the tick's ``command_nm``; ``last_scales`` (λ, the motion scale and β of
        the last tick) limits how fast they change (``scale_rise_per_s``, ``power_cap_rate_per_s``,
        :mod:`.loop_stability`)."""
        q, dq = kernel_array(q), kernel_array(dq)
        period_s = float(control_period_s) if control_period_s is not None and control_period_s > 0.0 else 0.0
        if self.dynamics_compiled:
            record = chain_controller_tick(q, dq, *self._chain_tables, goal.kernel_matrix, stiffness_scale, period_s,
                                           last_task_nm, max_change_nm, last_scales, *self._constant_inputs)
        else:
            state = RobotState(self.robot.model, self._data, q, dq, self._frame_ids, self._frames)
            record = pinocchio_controller_tick(
                q, dq, state.mass_matrix, state.jacobian_world, state.nonlinear_nm, state.gravity_nm, state.frames,
                goal.kernel_matrix, stiffness_scale, period_s, last_task_nm, max_change_nm, last_scales,
                *self._constant_inputs)
        return ControllerTick(record, self._record_layout, self._contact_names, self.config.energy_limit_j,
                              self.config.power_limit_w, stiffness_scale)
