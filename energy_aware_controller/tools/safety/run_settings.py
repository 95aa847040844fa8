"""What every case of a Monte Carlo run shares: run length, controller configuration, shaping, delay, encoder."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import InputError
from ...description import config_path
from ...sim.command_delay import MAX_DELAY_TICKS
from ...sim.mujoco_plant import PlantOptions

SHAPINGS = ("core", "whole_sum")


@dataclass(frozen=True)
class RunSettings:
    """What every case of a run shares."""

    seconds: float = 6.0
    config_file: str = ""                     # empty = the packaged config/iiwa7.yaml
    torque_rate_limit_nm_per_s: float | None = None   # None = the config's
    plant: PlantOptions = field(default_factory=PlantOptions)
    shaping: str = "core"
    """``core``: the ControlLoop's shaping (task torques → rate limit, + constraint fields →
    saturation). ``whole_sum``: the shaping the core had before the Monte Carlo's finding,
    reproduced here for comparison — the rate limit on the whole sum, fields included."""
    command_delay_ticks: int = 1
    """d: the command computed from the state of tick k acts from tick k + d
    (:class:`~..sim.command_delay.CommandDelay`); 1 = a real-time loop's answer after the
    next state, FRI's one-cycle turnaround. The controller is told the same d
    (``loop_delay_ticks``) when its configuration knows that parameter."""
    controller_loop_delay_ticks: int | None = None
    """The delay the controller is told (``loop_delay_ticks``); None = ``command_delay_ticks``.
    A smaller value than the plant's delay shows what caps designed for a shorter delay do."""
    controller_overrides: dict = field(default_factory=dict)
    """Further controller parameters (e.g. ``{"stability_caps": False}``: the paper's gains)."""
    encoder_resolution_rad: float = 0.0
    """> 0: the controller gets quantised positions and differenced velocities
    (:class:`~..sim.encoder_model.EncoderModel`); 0: the plant's exact q and q̇."""

    def __post_init__(self) -> None:
        if self.shaping not in SHAPINGS:
            raise InputError(f"shaping must be one of {SHAPINGS}, got {self.shaping!r}")
        if not (np.isfinite(self.seconds) and self.seconds > 0.0):
            raise InputError(f"seconds must be finite and > 0, got {self.seconds!r}")
        d = self.command_delay_ticks
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 0 <= d <= MAX_DELAY_TICKS:
            raise InputError(f"command_delay_ticks must be a whole number in [0, {MAX_DELAY_TICKS}], got {d!r}")
        told = self.controller_loop_delay_ticks
        if told is not None and (isinstance(told, bool) or not isinstance(told, (int, np.integer))
                                 or not 0 <= told <= MAX_DELAY_TICKS):
            raise InputError(f"controller_loop_delay_ticks must be None or a whole number in [0, {MAX_DELAY_TICKS}], "
                             f"got {told!r}")
        r = self.encoder_resolution_rad
        if isinstance(r, bool) or not isinstance(r, (int, float, np.floating)) or not (np.isfinite(r) and r >= 0.0):
            raise InputError(f"encoder_resolution_rad must be finite and >= 0, got {r!r}")

    @property
    def told_delay_ticks(self) -> int:
        return int(self.command_delay_ticks if self.controller_loop_delay_ticks is None
                   else self.controller_loop_delay_ticks)

    def resolved_config(self) -> Path:
        return Path(self.config_file) if self.config_file else config_path("iiwa7.yaml")
