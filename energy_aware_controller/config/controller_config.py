"""Typed, validated controller configuration, built from ROS-style parameters.

One schema serves both users of the configuration: the YAML file (ROS 2 parameter
file format, ``/**/controller: ros__parameters: ...``, nested keys = dotted
parameter names) read by :func:`load_controller_config`, and the controller node's
ROS parameters. :func:`parameter_specs` describes every parameter once — type,
default, unit, range, description (:class:`.parameter_spec.ParameterSpec`) — and
:func:`controller_config_from_parameters` turns a flat ``{name: value}`` mapping into frozen dataclasses, raising
:class:`ConfigError` naming the parameter and value on anything invalid. Unknown
parameters are rejected, so nothing declared is ever silently ignored.

Matrices are given row-major: a 3×3 stiffness as 1 value (isotropic), 3 values
(diagonal) or 9 values; the n×n damping as 1, n or n·n values.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ConfigError
from ..model.iiwa7 import IIWA7_JOINT_NAMES
from .parameter_spec import ParameterSpec, check_value
from .yaml_file import read_yaml_mapping
from ..control.spatial_spring import SpatialStiffness
from ..control.wall_definitions import ConstrainedPoint, VirtualWall



_STATIC = [
    ParameterSpec("robot_description_file", "string", "",
                  "URDF of the arm; empty = the packaged KUKA LBR iiwa 7 R800", runtime=False),
    ParameterSpec("base_frame", "string", "link_0", "robot base frame; goals must be expressed in it",
                  runtime=False),
    ParameterSpec("ee_frame", "string", "link_ee", "end-effector (flange) frame the spring pulls, frame 7",
                  runtime=False),
    ParameterSpec("joint_names", "string[]", list(IIWA7_JOINT_NAMES),
                  "controlled joints, in the order of effort_commands", runtime=False),
    ParameterSpec("locked_joints.names", "string[]", [], "URDF joints fixed in the model (e.g. gripper fingers)",
                  runtime=False),
    ParameterSpec("locked_joints.positions", "double[]", [], "positions of the locked joints", "rad|m",
                  runtime=False),
    ParameterSpec("stiffness.translational_n_per_m", "double[]", [2000.0],
                  "K_t of eq. (4): 1, 3 (diagonal) or 9 (row-major) values; symmetric positive definite", "N/m"),
    ParameterSpec("stiffness.rotational_nm_per_rad", "double[]", [100.0],
                  "K_r of eq. (4): 1, 3 or 9 values; symmetric positive definite", "N m/rad"),
    ParameterSpec("stiffness.coupling_n_per_rad", "double[]", [0.0],
                  "K_c of eq. (4): 1, 3 or 9 values; symmetric", "N/rad"),
    ParameterSpec("energy_limit_j", "double", 2.0, "E_max of eq. (10): stored energy cap", "J", 1e-6, 1e3),
    ParameterSpec("power_limit_w", "double", 0.5, "P_max of eq. (15): motion power cap", "W", 1e-6, 1e4),
    ParameterSpec("damping_nms_per_rad", "double[]", [5.0],
                  "B_init of eq. (14): 1, n (diagonal) or n*n values; symmetric positive definite",
                  "N m s/rad"),
    ParameterSpec("rotor_inertia_kgm2", "double[]", [0.001],
                  "reflected rotor inertia of each joint (1 or n values), added to M(q); the stability caps "
                  "rely on it, so give the smallest the arm can have", "kg m^2", runtime=False),
    ParameterSpec("payload.mass_kg", "double", 0.0, "tool payload mass carried by ee_frame (point mass)",
                  "kg", 0.0, 100.0, runtime=False),
    ParameterSpec("payload.com_in_ee_m", "double[]", [0.0, 0.0, 0.0],
                  "payload centre of mass in the ee_frame", "m", runtime=False),
    ParameterSpec("compensate_gravity", "bool", True,
                  "add g(q) to the command; false when the robot compensates gravity itself (KUKA FRI "
                  "torque mode with the bridge's remove_gravity off)", runtime=False),
    ParameterSpec("compensate_coriolis", "bool", True, "add C(q, q̇) q̇ to the command"),
    ParameterSpec("torque_limits_nm", "double[]", [], "per-joint |τ| limits; empty = the URDF effort limits",
                  "N m"),
    ParameterSpec("torque_rate_limit_nm_per_s", "double", 1000.0,
                  "largest change per second of a joint's task torque (motion, damping, Coriolis, gravity; "
                  "1 N m per ms); the wall and joint-limit fields are added after it, never delayed; "
                  "then per-joint saturation; 0 = off", "N m/s", 0.0, 1e7),
    ParameterSpec("stiffness_ramp_s", "double", 0.5,
                  "on (re-)activation the spring stiffness ramps from 0 to full over this time", "s", 0.0, 60.0),
    ParameterSpec("goal_filter_time_constant_s", "double", 0.02,
                  "the goal the spring pulls to follows each new goal pose as a first-order filter of this time "
                  "constant (position along the line, rotation along the geodesic): a goal stream's steps (a "
                  "100 Hz trajectory) reach the joints as ramps, not as torque jumps that the power cap answers "
                  "with a jump of its own (an extension to the paper; control/goal_filter.py); 0 = each goal acts "
                  "at once, the paper's", "s", 0.0, 10.0),
    ParameterSpec("joint_limits.enabled", "bool", True, "joint limit avoidance (eq. 23) on/off"),
    ParameterSpec("joint_limits.lower_rad", "double[]", [], "lower limits; empty = the URDF's", "rad"),
    ParameterSpec("joint_limits.upper_rad", "double[]", [], "upper limits; empty = the URDF's", "rad"),
    ParameterSpec("joint_limits.activation_distance_rad", "double[]", [0.2],
                  "q̲_J = q̄_J of eq. (23): 1 or n values, > 0", "rad"),
    ParameterSpec("joint_limits.gain", "double", 0.025, "Ω of eq. (23)", "N m rad^2", 0.0, 1e3),
    ParameterSpec("joint_limits.damping_ratio", "double", 0.7,
                  "ζ of the damping added inside the joint-limit zones (an extension to the paper, "
                  "control/field_damping.py); 0 = the paper's undamped field", "", 0.0, 10.0),
    ParameterSpec("velocity_limits.fraction", "double", 0.0,
                  "soft joint velocity limit as a fraction of the URDF (data-sheet) velocity limits; "
                  "faster joints are damped (an extension to the paper, control/field_damping.py); 0 = off "
                  "(the default: with FRI's extra cycle of delay it can excite the light wrist joints)",
                  "", 0.0, 1.0),
    ParameterSpec("velocity_limits.gain_nms_per_rad", "double", 30.0,
                  "damping beyond the soft velocity limit (within the joint's stability budget)",
                  "N m s/rad", 0.0, 1e4),
    ParameterSpec("loop_delay_ticks", "int", 1,
                  "ticks between a state and the tick its command acts on: 0 for the sim's lockstep, 1 for "
                  "FRI, 2 for the real-time sim (on a busy machine its answers land 1-2 states late); every "
                  "feedback gain is capped so the loop is stable with this delay (control/loop_stability.py)",
                  "ticks", 0, 3),
    ParameterSpec("loop_period_s", "double", 0.001,
                  "the loop's period, as the stability caps assume it (the sim's step, FRI's send period)", "s",
                  1e-4, 0.1),
    ParameterSpec("stability_caps", "bool", True,
                  "cap every feedback gain for the loop's delay and period (an extension to the paper; "
                  "false = the paper's gains, which a light joint with a delayed loop turns into a limit cycle)"),
    ParameterSpec("scale_rise_per_s", "double", 10.0,
                  "λ (eq. 12) and the motion torque's power-cap scale fall at once but rise at most this much per "
                  "second: switched back up at every tick they are a high-gain velocity feedback that a delayed "
                  "loop turns into a limit cycle (control/loop_stability.py); 0 = at once, the paper's", "1/s",
                  0.0, 1e4),
    ParameterSpec("power_cap_rate_per_s", "double", 20.0,
                  "β (eq. 15) and the motion torque's power-cap scale move towards the values that hold the "
                  "power at P_max by at most this much per second, both ways: jumped at once they are a "
                  "relaxation oscillator (the scale falls at once, the arm slows, the scale climbs back) that "
                  "rings a joint at ~50 Hz with one tick of loop delay; the power may exceed P_max for a few "
                  "ms (control/loop_stability.py); 0 = at once, the paper's (then scale_rise_per_s limits the "
                  "scale's rise)", "1/s", 0.0, 1e4),
    ParameterSpec("wall_approach.deceleration_m_per_s2", "double", 0.1,
                  "a point approaching a wall faster than this deceleration could still stop it before the "
                  "wall's saturation distance is braked along the push, also in front of the zone "
                  "(control/field_damping.py); 0 = off, the paper's", "m/s²", 0.0, 1e3),
    ParameterSpec("wall_approach.time_constant_s", "double", 0.02,
                  "the approach braking removes the excess speed with this time constant (within each "
                  "joint's stability budget)", "s", 1e-4, 10.0),
    ParameterSpec("motion_torque_rise_nm_per_s", "double", 10.0,
                  "the motion torque (the λ-scaled spring) rises at most this much per second on its largest "
                  "joint entry, falls at once: a goal step then starts the arm without a torque pulse "
                  "(control/saturation.py); 0 = at once, the paper's", "N m/s", 0.0, 1e6),
    ParameterSpec("motion_torque_rise_free_nm", "double", 1.0,
                  "up to this size (largest joint entry) the motion torque is not rise-limited: a rate "
                  "limit on the small torques around an equilibrium would lag the spring's loop", "N m",
                  0.0, 1e4),
    ParameterSpec("stability_gain_margin", "double", 2.0,
                  "how far below the stability bounds the caps keep the gains (2 = half the bound)", "",
                  1.0, 100.0),
    ParameterSpec("joint_limits.saturation_distance_rad", "double", 0.02,
                  "closer to (or past) a limit the torque stays at its value at this distance", "rad",
                  1e-6, 1.0),
    ParameterSpec("points.names", "string[]", [], "constrained link points (each needs points.<name>.link)",
                  runtime=False),
    ParameterSpec("walls.names", "string[]", [], "virtual walls (each needs walls.<name>.corners_m ...)",
                  runtime=False),
]


def _point_specs(name: str) -> list[ParameterSpec]:
    prefix = f"points.{name}."
    return [
        ParameterSpec(prefix + "link", "string", "", f"link (frame) that carries point {name}", runtime=False),
        ParameterSpec(prefix + "offset_m", "double[]", [0.0, 0.0, 0.0],
                      f"position of point {name} in its link frame", "m", runtime=False),
        ParameterSpec(prefix + "radius_m", "double", 0.0,
                      f"radius of the sphere around point {name} kept out of walls", "m", 0.0, 1.0),
    ]


def _wall_specs(name: str) -> list[ParameterSpec]:
    prefix = f"walls.{name}."
    return [
        ParameterSpec(prefix + "enabled", "bool", True, f"wall {name} on/off"),
        ParameterSpec(prefix + "corners_m", "double[]", [], f"the 4 corners of wall {name}, 12 values, any order",
                      "m"),
        ParameterSpec(prefix + "allowed_direction", "double[]", [], f"a vector pointing to the side of wall "
                      f"{name} the robot must stay on", ""),
        ParameterSpec(prefix + "points", "string[]", [], f"constrained points wall {name} acts on"),
        ParameterSpec(prefix + "activation_distance_m", "double", 0.05, f"x of eq. (19) for wall {name}", "m",
                      1e-4, 1.0),
        ParameterSpec(prefix + "gamma", "double", 2.0, f"γ of eq. (19) for wall {name}", "", 1e-3, 10.0),
        ParameterSpec(prefix + "repulsive_stiffness_n_per_m", "double[]", [10.0],
                      f"L of eq. (17) for wall {name}: 1, 3 or 9 values, positive definite", "N/m"),
        ParameterSpec(prefix + "damping_ratio", "double", 0.7,
                      f"ζ of the damping along the push of wall {name} inside its zone (an extension to the "
                      "paper, control/field_damping.py); 0 = the paper's undamped field", "", 0.0, 10.0),
        ParameterSpec(prefix + "saturation_distance_m", "double", 0.005,
                      f"closer to (or behind) wall {name} the push stays at its value at this distance", "m",
                      1e-5, 1.0),
    ]


def parameter_specs(values: Mapping[str, Any] | None = None) -> list[ParameterSpec]:
    """Every parameter, including one block per point and wall named in ``values``."""
    values = values or {}
    specs = list(_STATIC)
    for name in values.get("points.names", []) or []:
        specs += _point_specs(str(name))
    for name in values.get("walls.names", []) or []:
        specs += _wall_specs(str(name))
    return specs


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointLimitSettings:
    enabled: bool
    lower_rad: tuple[float, ...]
    upper_rad: tuple[float, ...]
    activation_distance_rad: tuple[float, ...]
    gain: float
    saturation_distance_rad: float
    damping_ratio: float


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the control law needs besides the robot model (see :func:`parameter_specs`)."""

    robot_description_file: str
    base_frame: str
    ee_frame: str
    joint_names: tuple[str, ...]
    locked_joints: dict
    payload_mass_kg: float
    payload_com_in_ee_m: tuple[float, ...]
    stiffness: SpatialStiffness
    energy_limit_j: float
    power_limit_w: float
    damping_values: tuple[float, ...]
    compensate_gravity: bool
    compensate_coriolis: bool
    torque_limits_nm: tuple[float, ...]
    torque_rate_limit_nm_per_s: float
    stiffness_ramp_s: float
    goal_filter_time_constant_s: float
    velocity_limit_fraction: float
    velocity_limit_gain_nms_per_rad: float
    joint_limits: JointLimitSettings
    loop_delay_ticks: int
    loop_period_s: float
    stability_caps: bool
    stability_gain_margin: float
    scale_rise_per_s: float
    power_cap_rate_per_s: float
    motion_torque_rise_nm_per_s: float
    motion_torque_rise_free_nm: float
    wall_approach_deceleration_m_per_s2: float
    wall_approach_time_constant_s: float
    rotor_inertia_kgm2: tuple[float, ...]
    points: tuple[ConstrainedPoint, ...]
    walls: tuple[VirtualWall, ...]
    parameters: dict  # the flat values it was built from (complete, defaults filled in)


def matrix3_from_values(values, name: str) -> np.ndarray:
    """1 (isotropic), 3 (diagonal) or 9 (row-major) values → 3×3."""
    array = _finite_array(values, name)
    if array.size == 1:
        return float(array[0]) * np.eye(3)
    if array.size == 3:
        return np.diag(array)
    if array.size == 9:
        return array.reshape(3, 3)
    raise ConfigError(f"{name} needs 1, 3 or 9 values, got {array.size}: {array.tolist()}")


def square_from_values(values, n: int, name: str) -> np.ndarray:
    """1, n (diagonal) or n·n (row-major) values → n×n."""
    array = _finite_array(values, name)
    if array.size == 1:
        return float(array[0]) * np.eye(n)
    if array.size == n:
        return np.diag(array)
    if array.size == n * n:
        return array.reshape(n, n)
    raise ConfigError(f"{name} needs 1, {n} or {n * n} values for {n} joints, got {array.size}")


def _finite_array(values, name: str) -> np.ndarray:
    try:
        array = np.asarray(list(values) if not np.isscalar(values) else [values], dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be numbers, got {values!r}") from exc
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{name} must be finite, got {array.tolist()}")
    return array


def complete_parameters(values: Mapping[str, Any]) -> dict:
    """Type-check ``values`` against the schema, reject unknown names, fill in defaults."""
    specs = {spec.name: spec for spec in parameter_specs(values)}
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ConfigError(f"unknown parameter(s) {unknown}; see parameter_specs() for the valid names")
    return {name: check_value(spec, values[name]) if name in values else spec.default
            for name, spec in specs.items()}


def controller_config_from_parameters(values: Mapping[str, Any]) -> ControllerConfig:
    """Build and validate the configuration from flat ``{dotted.name: value}`` parameters.

    Raises:
        ConfigError: naming the parameter and the value at fault. Checks that need the
            robot model (joint and link names, vector sizes) happen when the controller
            is built.
    """
    p = complete_parameters(values)
    stiffness = SpatialStiffness(
        matrix3_from_values(p["stiffness.translational_n_per_m"], "stiffness.translational_n_per_m"),
        matrix3_from_values(p["stiffness.rotational_nm_per_rad"], "stiffness.rotational_nm_per_rad"),
        matrix3_from_values(p["stiffness.coupling_n_per_rad"], "stiffness.coupling_n_per_rad"),
    )
    names, positions = p["locked_joints.names"], p["locked_joints.positions"]
    if len(names) != len(positions):
        raise ConfigError(f"locked_joints.names has {len(names)} entries but locked_joints.positions "
                          f"has {len(positions)}")
    if len(set(p["joint_names"])) != len(p["joint_names"]):
        raise ConfigError(f"joint_names has duplicates: {p['joint_names']}")
    points = []
    for name in p["points.names"]:
        link = p[f"points.{name}.link"]
        if not link:
            raise ConfigError(f"point {name!r} needs points.{name}.link")
        points.append(ConstrainedPoint(name, link, np.asarray(p[f"points.{name}.offset_m"]),
                                       p[f"points.{name}.radius_m"]))
    if len({pt.name for pt in points}) != len(points):
        raise ConfigError(f"points.names has duplicates: {p['points.names']}")
    known_points = {pt.name for pt in points}
    walls = []
    for name in p["walls.names"]:
        prefix = f"walls.{name}."
        missing = sorted(set(p[prefix + "points"]) - known_points)
        if missing:
            raise ConfigError(f"wall {name!r} acts on unknown point(s) {missing}; known: {sorted(known_points)}")
        if len(p[prefix + "corners_m"]) != 12:
            raise ConfigError(f"{prefix}corners_m needs 12 values (4 corners), got {len(p[prefix + 'corners_m'])}")
        if len(p[prefix + "allowed_direction"]) != 3:
            raise ConfigError(f"{prefix}allowed_direction needs 3 values, got {p[prefix + 'allowed_direction']}")
        walls.append(VirtualWall(
            name=name,
            corners_m=np.asarray(p[prefix + "corners_m"]),
            allowed_direction=np.asarray(p[prefix + "allowed_direction"]),
            point_names=tuple(p[prefix + "points"]),
            activation_distance_m=p[prefix + "activation_distance_m"],
            gamma=p[prefix + "gamma"],
            repulsive_stiffness_n_per_m=matrix3_from_values(p[prefix + "repulsive_stiffness_n_per_m"],
                                                            prefix + "repulsive_stiffness_n_per_m"),
            saturation_distance_m=p[prefix + "saturation_distance_m"],
            enabled=p[prefix + "enabled"],
            damping_ratio=p[prefix + "damping_ratio"],
        ))
    return ControllerConfig(
        robot_description_file=p["robot_description_file"],
        base_frame=p["base_frame"],
        ee_frame=p["ee_frame"],
        joint_names=tuple(p["joint_names"]),
        locked_joints=dict(zip(names, positions)),
        payload_mass_kg=p["payload.mass_kg"],
        payload_com_in_ee_m=tuple(p["payload.com_in_ee_m"]),
        stiffness=stiffness,
        energy_limit_j=p["energy_limit_j"],
        power_limit_w=p["power_limit_w"],
        damping_values=tuple(p["damping_nms_per_rad"]),
        compensate_gravity=p["compensate_gravity"],
        compensate_coriolis=p["compensate_coriolis"],
        torque_limits_nm=tuple(p["torque_limits_nm"]),
        torque_rate_limit_nm_per_s=p["torque_rate_limit_nm_per_s"],
        stiffness_ramp_s=p["stiffness_ramp_s"],
        goal_filter_time_constant_s=p["goal_filter_time_constant_s"],
        velocity_limit_fraction=p["velocity_limits.fraction"],
        velocity_limit_gain_nms_per_rad=p["velocity_limits.gain_nms_per_rad"],
        joint_limits=JointLimitSettings(
            enabled=p["joint_limits.enabled"],
            lower_rad=tuple(p["joint_limits.lower_rad"]),
            upper_rad=tuple(p["joint_limits.upper_rad"]),
            activation_distance_rad=tuple(p["joint_limits.activation_distance_rad"]),
            gain=p["joint_limits.gain"],
            saturation_distance_rad=p["joint_limits.saturation_distance_rad"],
            damping_ratio=p["joint_limits.damping_ratio"],
        ),
        loop_delay_ticks=int(p["loop_delay_ticks"]),
        loop_period_s=p["loop_period_s"],
        stability_caps=p["stability_caps"],
        stability_gain_margin=p["stability_gain_margin"],
        scale_rise_per_s=p["scale_rise_per_s"],
        power_cap_rate_per_s=p["power_cap_rate_per_s"],
        motion_torque_rise_nm_per_s=p["motion_torque_rise_nm_per_s"],
        motion_torque_rise_free_nm=p["motion_torque_rise_free_nm"],
        wall_approach_deceleration_m_per_s2=p["wall_approach.deceleration_m_per_s2"],
        wall_approach_time_constant_s=p["wall_approach.time_constant_s"],
        rotor_inertia_kgm2=tuple(p["rotor_inertia_kgm2"]),
        points=tuple(points),
        walls=tuple(walls),
        parameters=p,
    )


def flatten_parameters(tree: Mapping[str, Any], prefix: str = "") -> dict:
    """Nested YAML mapping → ``{dotted.name: value}`` (the ROS 2 parameter convention)."""
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_parameters(value, name + "."))
        else:
            flat[name] = value
    return flat


def read_parameter_file(path: str | Path, node_name: str = "controller") -> dict:
    """The flat parameters of ``node_name`` in a ROS 2 parameter file.

    Accepts the keys ``/**/<node>``, ``/**``, ``<node>`` or ``/<node>`` (merged in that order
    of increasing precedence), each holding ``ros__parameters``.
    """
    path = Path(path)
    document = read_yaml_mapping(path, "configuration")
    flat: dict = {}
    found = False
    for key in ("/**", f"/**/{node_name}", node_name, f"/{node_name}"):
        section = document.get(key)
        if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
            flat.update(flatten_parameters(section["ros__parameters"]))
            found = True
    if not found:
        raise ConfigError(f"configuration file {str(path)!r} has no '/**/{node_name}: ros__parameters:' section")
    return flat


def load_controller_config(path: str | Path, node_name: str = "controller",
                           overrides: Mapping[str, Any] | None = None) -> ControllerConfig:
    """Read and validate a controller YAML file (ROS 2 parameter file format)."""
    flat = read_parameter_file(path, node_name)
    flat.update(overrides or {})
    return controller_config_from_parameters(flat)
