"""The ``sim`` node's validated configuration, read from its parameters (declared from
the schema in ``config/node_parameters/sim.py``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..config.node_parameters.sim import CLOCK_MODES, RENAMED_PARAMETERS, SIM_PARAMETERS
from ..sim.mujoco_plant import PlantOptions
from .parameters import declare_specs


@dataclass(frozen=True)
class SimNodeConfig:
    """The node's parameters, validated (``config/node_parameters/sim.py`` gives units and ranges)."""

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


def read_sim_parameters(node) -> tuple[SimNodeConfig, bool]:
    """Declare the sim's parameters on ``node`` and validate them: the read-only ones as
    the configuration, and the one runtime parameter, ``paused``.

    Raises:
        ConfigError: a value out of range, of the wrong type, or inconsistent, naming it.
    """
    values = declare_specs(node, SIM_PARAMETERS, RENAMED_PARAMETERS)
    try:
        config = SimNodeConfig(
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
            payload_mass_kg=float(values["payload.mass_kg"]),
            payload_com_in_flange_m=tuple(float(v) for v in values["payload.com_in_ee_m"]),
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
    return config, bool(values["paused"])
