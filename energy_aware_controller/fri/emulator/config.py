"""The emulated robot's settings: what a Sunrise application would configure for its FRI session."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError
from ...model.iiwa7 import IIWA7_FRI_EMULATOR_START_POSE_RAD
from ..schema import schema_for
from ..wire import NUMBER_OF_JOINTS


DEFAULT_ROBOT_PORT = 30201  # the emulator's own UDP port (the client keeps KUKA's 30200 on the same host)
EMULATED_COMMAND_MODES = ("TORQUE", "POSITION", "JOINT_POSITION", "WRENCH")


@dataclass(frozen=True)
class EmulatorConfig:
    """The emulated robot's settings (what a Sunrise application would configure)."""

    fri_version: str = "1.15"
    send_period_ms: int = 1
    receive_multiplier: int = 1
    client_host: str = "127.0.0.1"
    client_port: int = 30200
    bind_host: str = "127.0.0.1"
    bind_port: int = DEFAULT_ROBOT_PORT
    client_command_mode: str = "TORQUE"
    stiffness_nm_per_rad: tuple[float, ...] = (0.0,) * NUMBER_OF_JOINTS
    damping_nms_per_rad: tuple[float, ...] = (0.0,) * NUMBER_OF_JOINTS
    initial_position_rad: tuple[float, ...] = IIWA7_FRI_EMULATOR_START_POSE_RAD
    auto_start_commanding: bool = True
    commanding_delay_s: float = 0.1
    commanding_wait_cycles: int = 10
    quality_window: int = 200
    reply_deadline_cycles: int = 1
    velocity_limit_factor: float = 2.0
    loss_probability: float = 0.0
    duplicate_probability: float = 0.0
    delay_s: float = 0.0
    seed: int = 0
    urdf_path: str = ""

    def __post_init__(self) -> None:
        schema = schema_for(self.fri_version)
        if int(self.send_period_ms) != self.send_period_ms or not 1 <= self.send_period_ms <= 10:
            raise ConfigError(f"send_period_ms must be an integer in 1..10, got {self.send_period_ms!r}")
        if not 0 <= int(self.receive_multiplier) <= 100:
            raise ConfigError(f"receive_multiplier must be in 0..100, got {self.receive_multiplier!r}")
        if self.client_command_mode not in schema.enums["ClientCommandMode"]:
            raise ConfigError(f"client_command_mode {self.client_command_mode!r} is not one of "
                              f"{list(schema.enums['ClientCommandMode'])} (FRI {self.fri_version})")
        if self.client_command_mode not in EMULATED_COMMAND_MODES:
            emulated = [mode for mode in EMULATED_COMMAND_MODES if mode in schema.enums["ClientCommandMode"]]
            raise ConfigError(f"client_command_mode {self.client_command_mode!r} is not emulated; "
                              f"the emulator emulates {emulated} (FRI {self.fri_version})")
        if not 0 <= int(self.bind_port) <= 65535 or not 1 <= int(self.client_port) <= 65535:
            raise ConfigError(f"bind_port must be in 0..65535 and client_port in 1..65535, "
                              f"got {self.bind_port!r} / {self.client_port!r}")
        for name in ("stiffness_nm_per_rad", "damping_nms_per_rad", "initial_position_rad"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != (NUMBER_OF_JOINTS,) or not np.all(np.isfinite(values)):
                raise ConfigError(f"{name} needs {NUMBER_OF_JOINTS} finite values, got {getattr(self, name)!r}")
            if name != "initial_position_rad" and np.any(values < 0):
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("loss_probability", "duplicate_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        for name in ("delay_s", "commanding_delay_s"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {getattr(self, name)!r}")
        if not (np.isfinite(self.velocity_limit_factor) and self.velocity_limit_factor > 0):
            raise ConfigError(f"velocity_limit_factor must be finite and > 0, got {self.velocity_limit_factor!r}")
        if self.quality_window < 10:
            raise ConfigError(f"quality_window must be >= 10 messages, got {self.quality_window!r}")
        if not 1 <= self.reply_deadline_cycles <= 1000:
            raise ConfigError(f"reply_deadline_cycles must be in 1..1000, got {self.reply_deadline_cycles!r}")
        if self.commanding_wait_cycles < 1:
            raise ConfigError(f"commanding_wait_cycles must be >= 1, got {self.commanding_wait_cycles!r}")
