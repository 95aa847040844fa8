"""The FRI client's configuration, validated once."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError
from .commands import POSITION_SOURCES
from ..schema import fri_version_of, schema_for
from .torque_guard import TorqueGuardConfig
from ..wire import NUMBER_OF_JOINTS


@dataclass(frozen=True)
class FriClientConfig:
    """Everything the client needs; validated once (units in the names)."""

    torque_limit_nm: tuple[float, ...]
    fri_version: str = "1.15"
    bind_host: str = "0.0.0.0"
    bind_port: int = 30200
    remote_host: str = ""
    remote_port: int = 0
    remove_gravity: bool = True
    position_source: str = "measured"
    command_timeout_s: float = 0.05
    max_torque_rate_nm_per_s: float = 5000.0
    velocity_cutoff_hz: float = 200.0
    connection_timeout_s: float = 0.5
    busy_poll: bool = False

    @classmethod
    def from_parameters(cls, values: dict, torque_limit_nm) -> "FriClientConfig":
        """The configuration from the ``fri_bridge`` node's parameter values (the names of
        :mod:`energy_aware_controller.config.node_parameters.fri_bridge`) and the arm's
        torque limits (N m, one per joint).

        Raises:
            ConfigError: a value out of its range, an unsupported ``fri_version``, or
                ``busy_poll`` together with a real-time priority, naming the parameter.
        """
        config = cls(
            torque_limit_nm=tuple(float(v) for v in torque_limit_nm),
            fri_version=fri_version_of(values["fri_version"]),
            bind_host=str(values["bind_host"]),
            bind_port=int(values["port"]),
            remote_host=str(values["remote_host"]),
            remote_port=int(values["remote_port"]),
            remove_gravity=bool(values["remove_gravity"]),
            position_source=str(values["position_source"]),
            command_timeout_s=float(values["command_timeout_s"]),
            max_torque_rate_nm_per_s=float(values["max_torque_rate_nm_per_s"]),
            velocity_cutoff_hz=float(values["velocity_filter_cutoff_hz"]),
            connection_timeout_s=float(values["connection_timeout_s"]),
            busy_poll=bool(values["busy_poll"]),
        )
        realtime_priority = int(values["realtime_priority"])
        if config.busy_poll and realtime_priority > 0:
            raise ConfigError("busy_poll:=true would keep one CPU core busy at real-time priority "
                              f"{realtime_priority}: set realtime_priority:=0 with it")
        return config

    def __post_init__(self) -> None:
        schema_for(self.fri_version)
        if not 0 <= int(self.bind_port) <= 65535:
            raise ConfigError(f"bind_port must be in 0..65535, got {self.bind_port!r}")
        if not 0 <= int(self.remote_port) <= 65535:
            raise ConfigError(f"remote_port must be in 0..65535, got {self.remote_port!r}")
        if self.position_source not in POSITION_SOURCES:
            raise ConfigError(f"position_source must be one of {POSITION_SOURCES}, got {self.position_source!r}")
        for name in ("command_timeout_s", "connection_timeout_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be finite and > 0, got {value!r}")
        if len(self.torque_limit_nm) != NUMBER_OF_JOINTS:
            raise ConfigError(f"torque_limit_nm needs {NUMBER_OF_JOINTS} values, got {self.torque_limit_nm!r}")
        TorqueGuardConfig(tuple(self.torque_limit_nm), self.max_torque_rate_nm_per_s)
