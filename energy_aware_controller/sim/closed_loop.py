"""A controller and the simulated plant closed in-process, one control tick per physics
step (ROS-free): what the demo and the safety Monte Carlo run.

Tick k, at sim time ``t_k = k · dt`` (dt the plant's timestep, s):

1. the plant's joint state is read; with an :class:`.encoder_model.EncoderModel` the
   control sees quantised positions and differenced velocities, otherwise the exact
   q and q̇;
2. ``control(q, q̇, t_k)`` answers (e.g. :meth:`..control.control_loop.ControlLoop.step`,
   or a bare :meth:`..control.controller.EnergyAwareController.compute`); what it returns
   has ``torque_nm``;
3. ``shape``, when given, turns that answer into the torque to send (a caller's own
   shaping or checks); otherwise ``torque_nm`` is sent;
4. :class:`.plant_stepper.PlantStepper` steps the plant: the inputs due at t_k, the
   command through the transport delay (acting from tick k + d).

External loads that vary every tick (a shove's ramp) are set on ``plant.sim`` before
:meth:`ClosedLoop.step`; loads with a time are scheduled on ``plant.inputs``.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from .encoder_model import EncoderModel
from .plant_stepper import PlantStepper
from .simulation import StepReport


class ClosedLoopTick:
    """What one :meth:`ClosedLoop.step` did."""

    __slots__ = ("time_s", "q_rad", "dq_rad_per_s", "control", "torque_nm", "report")

    def __init__(self, time_s: float, q_rad: np.ndarray, dq_rad_per_s: np.ndarray, control: Any,
                 torque_nm: np.ndarray, report: StepReport):
        self.time_s = time_s            # t_k (s)
        self.q_rad = q_rad              # the plant's state at t_k (not the measured one)
        self.dq_rad_per_s = dq_rad_per_s
        self.control = control          # what ``control`` returned
        self.torque_nm = torque_nm      # the command sent (before the delay)
        self.report = report            # the plant step's report


class ClosedLoop:
    """``control`` closing the loop around ``plant`` (see the module docstring)."""

    def __init__(self, control: Callable[[np.ndarray, np.ndarray, float], Any], plant: PlantStepper,
                 encoder: EncoderModel | None = None):
        self.control = control
        self.plant = plant
        self.encoder = encoder

    @property
    def time_s(self) -> float:
        """Sim time of the next tick (s)."""
        return self.plant.step_count * self.plant.sim.timestep_s

    def reset(self, q_rad: Sequence[float] | None = None) -> None:
        """Plant at rest at ``q_rad``, time 0, delay, inputs and encoder empty."""
        self.plant.reset(q_rad)
        if self.encoder is not None:
            self.encoder.reset()

    def step(self, shape: Callable[[Any, float], np.ndarray] | None = None) -> ClosedLoopTick:
        """One tick (see the module docstring); ``shape(answer, t_k)`` gives the torque to send.

        Raises:
            whatever ``control`` or ``shape`` raise (the plant is then not stepped), and
            InputError for a command the plant does not take.
        """
        sim = self.plant.sim
        time_s = self.plant.step_count * sim.timestep_s
        q, dq = sim.q_rad, sim.qd_rad_per_s
        if self.encoder is None:
            q_seen, dq_seen = q, dq
        else:
            q_seen, dq_seen = self.encoder.measure(q)
        answer = self.control(q_seen, dq_seen, time_s)
        torque = answer.torque_nm if shape is None else shape(answer, time_s)
        report = self.plant.step(torque)
        return ClosedLoopTick(time_s, q, dq, answer, torque, report)
