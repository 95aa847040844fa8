"""The ``sim`` node's parameters: their table (default, description, range) and the
validated configuration read from them."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import ConfigError
from ..sim.command_delay import MAX_DELAY_TICKS
from ..sim.mujoco_plant import PlantOptions
from ..sim.simulation import IIWA7_START_POSE_RAD
from .node_support import declare_read_only_parameters

CLOCK_MODES = ("realtime", "lockstep")
IIWA7_JOINT_NAMES = ("A1", "A2", "A3", "A4", "A5", "A6", "A7")


@dataclass(frozen=True)
class SimNodeConfig:
    """The node's parameters, validated (see ``PARAMETERS`` for units and ranges)."""

    robot_description_file: str
    joint_names: tuple[str, ...]
    initial_positions_rad: tuple[float, ...]
    timestep_s: float
    publish_every_n_steps: int
    clock_mode: str
    lockstep_timeout_s: float
    command_timeout_s: float
    joint_damping_nms_per_rad: float
    armature_kgm2: float
    payload_mass_kg: float
    payload_com_in_flange_m: tuple[float, float, float]
    viewer: bool
    diagnostics_period_s: float
    clock_period_s: float = 0.01
    latency_log_file: str = ""
    command_delay_steps: int = 0
    encoder_resolution_rad: float = 0.0
    clock_topic: str = "/clock"

    def __post_init__(self) -> None:
        if self.clock_mode not in CLOCK_MODES:
            raise ConfigError(f"clock_mode must be one of {CLOCK_MODES}, got {self.clock_mode!r}")
        if len(self.initial_positions_rad) != len(self.joint_names):
            raise ConfigError(
                f"initial_positions_rad has {len(self.initial_positions_rad)} values "
                f"for {len(self.joint_names)} joint_names: {list(self.initial_positions_rad)!r}")
        if not np.all(np.isfinite(self.initial_positions_rad)):
            raise ConfigError(f"initial_positions_rad must be finite, got {list(self.initial_positions_rad)!r}")
        period_s = self.publish_every_n_steps * self.timestep_s
        if self.command_timeout_s <= period_s:
            raise ConfigError(
                f"command_timeout_s ({self.command_timeout_s!r} s) must exceed the publish "
                f"period publish_every_n_steps * timestep_s = {period_s!r} s")

    @property
    def plant_options(self) -> PlantOptions:
        return PlantOptions(
            timestep_s=self.timestep_s,
            joint_damping_nms_per_rad=self.joint_damping_nms_per_rad,
            armature_kgm2=self.armature_kgm2,
            payload_mass_kg=self.payload_mass_kg,
            payload_com_in_flange_m=self.payload_com_in_flange_m,
        )


# name: (default, description, (min, max) or None)
PARAMETERS = {
    "robot_description_file": (
        "", "URDF of the arm; '' = the packaged KUKA LBR iiwa 7 R800", None),
    "joint_names": (
        list(IIWA7_JOINT_NAMES),
        "every actuated joint once; order of effort_commands, external_joint_torques, "
        "initial_positions_rad and joint_states", None),
    "initial_positions_rad": (
        list(IIWA7_START_POSE_RAD),
        "start configuration (rad), one per joint; default: flange at ~(0.42, 0, 0.60) m, "
        "elbow bent, away from singularities and joint limits", None),
    "timestep_s": (0.001, "physics step (s)", (0.0001, 0.01)),
    "publish_every_n_steps": (1, "publish joint_states every N physics steps", (1, 1000)),
    "clock_period_s": (0.01, "sim time between /clock messages (s), each sent with the joint state that "
                       "reaches it; 0 = with every joint state", (0.0, 1.0)),
    "clock_mode": ("realtime", "'realtime' (paced by the wall clock) or 'lockstep' "
                   "(each publish waits for the answering command)", None),
    "lockstep_timeout_s": (0.1, "lockstep: wall time without an answer after which the state is "
                           "published again (sim time does not advance without one) (s)", (0.001, 60.0)),
    "command_timeout_s": (0.05, "sim time the states published since the last valid command may show "
                          "unanswered (each at most one period) before the brakes engage and hold the "
                          "position (s)", (0.001, 60.0)),
    "joint_damping_nms_per_rad": (0.2, "viscous damping added to every joint (N m s/rad)", (0.0, 100.0)),
    "armature_kgm2": (0.01, "reflected rotor inertia added to every joint (kg m^2)", (0.0, 10.0)),
    "payload_mass_kg": (0.0, "tool payload: point mass on the flange (kg)", (0.0, 50.0)),
    "payload_com_in_flange_m": ([0.0, 0.0, 0.0], "payload centre of mass in the flange frame (m)", None),
    "viewer": (False, "open the MuJoCo viewer (needs a display: without one the node says so and runs "
               "headless)", None),
    "clock_topic": ("/clock", "topic of the sim's clock; a relative name (e.g. 'clock') is in the node's "
                    "namespace, so two namespaced sims can share a domain (their use_sim_time nodes then "
                    "need -r /clock:=<namespace>/clock)", None),
    "diagnostics_period_s": (0.5, "wall-time period of /diagnostics (s)", (0.1, 1.0)),
    "command_delay_steps": (0, "the plant applies each effort command this many physics steps late (a "
                            "transport delay, to test the controller's delay margins; 0 = at once)",
                            (0, MAX_DELAY_TICKS)),
    "encoder_resolution_rad": (0.0, "joint_states positions rounded to this resolution and velocities "
                               "differenced from them, like a drive's encoders (0 = the exact state)", (0.0, 0.01)),
    "latency_log_file": ("", "benchmarks: at shutdown write the wall times (s, perf_counter) of every state published "
                         "(when its publish returned) and every valid command received (when its callback "
                         "began) to this JSON file; '' = off", None),
}


def read_sim_parameters(node) -> SimNodeConfig:
    """Declare :data:`PARAMETERS` on ``node`` (read-only) and validate them.

    Raises:
        ConfigError: a value out of range, of the wrong type, or inconsistent, naming it.
    """
    values = declare_read_only_parameters(node, PARAMETERS)
    try:
        return SimNodeConfig(
            robot_description_file=str(values["robot_description_file"]),
            joint_names=tuple(values["joint_names"]),
            initial_positions_rad=tuple(float(v) for v in values["initial_positions_rad"]),
            timestep_s=float(values["timestep_s"]),
            publish_every_n_steps=int(values["publish_every_n_steps"]),
            clock_mode=str(values["clock_mode"]),
            lockstep_timeout_s=float(values["lockstep_timeout_s"]),
            command_timeout_s=float(values["command_timeout_s"]),
            joint_damping_nms_per_rad=float(values["joint_damping_nms_per_rad"]),
            armature_kgm2=float(values["armature_kgm2"]),
            payload_mass_kg=float(values["payload_mass_kg"]),
            payload_com_in_flange_m=tuple(float(v) for v in values["payload_com_in_flange_m"]),
            viewer=bool(values["viewer"]),
            diagnostics_period_s=float(values["diagnostics_period_s"]),
            clock_period_s=float(values["clock_period_s"]),
            latency_log_file=str(values["latency_log_file"]),
            command_delay_steps=int(values["command_delay_steps"]),
            encoder_resolution_rad=float(values["encoder_resolution_rad"]),
            clock_topic=str(values["clock_topic"]),
        )
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"invalid parameters: {exc}") from exc
