"""The plant's side of a loop (ROS-free): each step applies the external inputs whose sim
time has come, passes the command through the transport delay and steps the plant.

Sim time is counted in whole steps: step k starts at ``k · dt_ns`` (ns, exact), the
time the inputs' stamps are compared with (:mod:`.input_schedule`). The command given
to step k is the one the caller has for that step; :class:`.command_delay.CommandDelay`
decides which command the plant applies (the one given ``command_delay_ticks`` steps
earlier). Shared by the in-process closed loop (:mod:`.closed_loop`) and the ``sim``
node, whose commands come over ROS.
"""
from __future__ import annotations

from typing import Sequence

from .command_delay import CommandDelay
from .input_schedule import InputSchedule
from .simulation import Simulation, StepReport


class PlantStepper:
    """A :class:`Simulation` stepped with delayed commands and inputs scheduled by sim time."""

    def __init__(self, sim: Simulation, command_delay_ticks: int = 0):
        self.sim = sim
        self.delay = CommandDelay(sim.n_joints, command_delay_ticks)
        self.inputs = InputSchedule()
        self.dt_ns = int(round(sim.timestep_s * 1e9))
        self.step_count = 0

    @property
    def time_ns(self) -> int:
        """Sim time at the start of the next step (ns)."""
        return self.step_count * self.dt_ns

    def reset(self, q_rad: Sequence[float] | None = None) -> None:
        """Plant back to time 0 at ``q_rad`` (:meth:`Simulation.reset`), delay and inputs empty."""
        self.sim.reset(q_rad)
        self.delay.reset()
        self.inputs.clear()
        self.step_count = 0

    def step(self, command_nm) -> StepReport:
        """One plant step: the due inputs, then ``command_nm`` through the delay.

        Raises:
            InputError: a due input or the delayed command is not what the plant takes.
        """
        sim = self.sim
        if len(self.inputs):
            for item in self.inputs.pop_due(self.step_count * self.dt_ns):
                if item.kind == "wrench":
                    sim.set_external_wrench(item.body, item.values[:3], item.values[3:])
                else:
                    sim.set_external_joint_torques(item.values)
        report = sim.step(self.delay.push(command_nm))
        self.step_count += 1
        return report
