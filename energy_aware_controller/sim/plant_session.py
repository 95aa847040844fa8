"""The simulated plant's side of its exchange with a controller (ROS-free): which effort
commands it takes, when it steps, when its brakes engage and release, and what each
published state carries.

* **Commands.** A command must have one finite value per joint. In ``lockstep`` a
  command that answers a state (its stamp, when it has one) answers the state last
  published: an answer to an older state is stale and dropped; only the first answer
  to a state counts, later ones are extra and dropped.
* **Steps.** Each state is ``steps_per_publish`` steps after the one before. In
  ``lockstep`` the answer to a state takes those steps at once and the next state goes
  out; with no answer for ``lockstep_timeout_s`` (steady clock) the same state goes out
  again (sim time waits; ``paused`` holds it without counting a timeout). In
  ``realtime`` the first command after a publish takes the steps to the next state at
  once, and the deadlines of :class:`.realtime_pacer.RealtimePacer` publish it (or step
  themselves when no command came).
* **Brakes.** :class:`.command_timeout.CommandTimeout` decides before each step; the
  step's clamping is reported unless the brakes held the arm.
* **States.** A state carries the plant's ``q``, ``q̇`` or the encoder's measurement of
  them (:class:`.encoder_model.EncoderModel`); ``/clock`` goes with the first state of
  each ``clock_period_s`` while someone listens.

What happens on the way is reported to a :class:`SessionEvents` (the node logs and
counts it); what a command or a parameter was refused for is returned.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .command_timeout import ENGAGE, RELEASE, CommandTimeout
from .encoder_model import EncoderModel
from .plant_stepper import PlantStepper
from .realtime_pacer import RealtimePacer
from .sim_diagnostics import SimSnapshot
from .simulation import Simulation

STALE_ANSWER = "stale answer"  # lockstep: answers a state older than the one last published
EXTRA_ANSWER = "extra answer"  # lockstep: the state last published was answered already
PUBLISH = "publish"            # a new state is due
PUBLISH_AGAIN = "publish again"  # lockstep: the state last published goes out once more


@dataclass(frozen=True)
class Refusal:
    """A command not taken: ``key`` groups its log lines, ``reason`` is the diagnostics'
    short form, ``text`` the log's."""

    key: str
    reason: str
    text: str


class SessionEvents:
    """What a :class:`PlantSession` reports as it goes; each method here does nothing."""

    def brakes_engaged(self, reason: str) -> None:
        """The command timeout engaged the brakes before a step, for ``reason``."""

    def brakes_released(self, reason: str) -> None:
        """A command released the brakes, which were on for ``reason``."""

    def clamped(self, joints: list[str], commanded_nm: np.ndarray, applied_nm: np.ndarray) -> None:
        """A step clamped the command of ``joints`` to their torque limits."""

    def lockstep_timeout(self, sim_time_s: float) -> None:
        """No answer came within the lockstep timeout to the state at ``sim_time_s``."""

    def realtime_lag(self, lag_s: float) -> None:
        """Real time: ``lag_s`` behind the wall clock, the pacer skipped ahead."""

    def states_dropped(self, count: int) -> None:
        """Real time: ``count`` states of steps taken at once to catch up were not published."""


class PlantSession:
    """The plant stepped, braked and published for a controller (see the module docstring).

    ``clock`` is the steady clock (s) the lockstep timeout is counted on.
    """

    def __init__(self, sim: Simulation, *, lockstep: bool, timestep_s: float, steps_per_publish: int,
                 command_delay_steps: int, command_timeout_s: float, lockstep_timeout_s: float,
                 clock_period_s: float, encoder_resolution_rad: float = 0.0, paused: bool = False,
                 events: SessionEvents | None = None, clock: Callable[[], float] = time.monotonic):
        self.sim = sim
        self.plant = PlantStepper(sim, command_delay_steps)
        self.n_joints = sim.n_joints
        self.dt_ns = self.plant.dt_ns
        self.lockstep = bool(lockstep)
        self.steps_per_publish = int(steps_per_publish)
        self.lockstep_timeout_s = float(lockstep_timeout_s)
        self.events = events if events is not None else SessionEvents()
        self.clock = clock
        self.brakes = CommandTimeout(command_timeout_s, timestep_s, self.steps_per_publish)
        self.pacer = RealtimePacer(timestep_s, self.steps_per_publish)
        self.encoder = (EncoderModel(encoder_resolution_rad, self.steps_per_publish * timestep_s)
                        if encoder_resolution_rad > 0.0 else None)
        self.clock_steps = max(1, int(round(clock_period_s / timestep_s)))
        self.next_clock_step = 0  # the step count from which the next state also goes out as /clock
        self.command_nm = np.zeros(self.n_joints)
        self.published_step = 0  # the step count of the last state published
        self.answered = False  # lockstep: an answer to the state last published has come
        self.waiting_since: float | None = None  # lockstep: steady clock of the last publish
        self.paused = bool(paused)
        self.resume_due = False  # lockstep: unpaused with an answer waiting, to be stepped

    @property
    def step_count(self) -> int:
        return self.plant.step_count

    @property
    def sim_time_s(self) -> float:
        return self.plant.step_count * self.dt_ns * 1e-9

    # ------------------------------------------------------------------ commands
    def take_command(self, command_nm: np.ndarray, answers_ns: int | None) -> Refusal | str | None:
        """Take ``command_nm`` (answering the state stamped ``answers_ns``, None: unstamped);
        None when taken, else a :class:`Refusal`, :data:`STALE_ANSWER` or :data:`EXTRA_ANSWER`."""
        if command_nm.shape != (self.n_joints,):
            return Refusal("command-length", f"wrong length {command_nm.size}",
                           f"{command_nm.size} values, expected {self.n_joints} "
                           f"(joints {list(self.sim.joint_names)})")
        if not np.isfinite(command_nm).all():
            return Refusal("command-finite", "non-finite value", f"non-finite value in {command_nm.tolist()}")
        if self.lockstep and answers_ns is not None and answers_ns != self.published_step * self.dt_ns:
            return STALE_ANSWER  # late, or repeated: the state it answers is gone
        if self.lockstep and self.answered:
            return EXTRA_ANSWER  # the first answer to the state counts
        self.command_nm = command_nm
        self.brakes.command_received(self.plant.step_count)
        if self.lockstep:
            self.answered = True
        return None

    def step_on_command(self) -> str | None:
        """The steps a command just taken starts; :data:`PUBLISH` when the next state is due."""
        if self.lockstep:
            if self.waiting_since is not None and not self.paused:
                self.step_ahead()
                return PUBLISH
        elif self.plant.step_count == self.published_step:
            self.step_ahead()  # the deadline publishes it
        return None

    def set_paused(self, paused) -> str | None:
        """Set the ``paused`` parameter; None when taken, else why not."""
        if not isinstance(paused, bool):
            return f"paused must be true or false, got {paused!r}"
        if not self.lockstep and paused:
            return "paused works in clock_mode lockstep only"
        self.paused = paused
        if not paused and self.lockstep and self.answered and self.waiting_since is not None:
            self.resume_due = True
        return None

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """One plant step with the brakes the command timeout decides."""
        sim = self.sim
        action = self.brakes.before_step(sim.braked, self.plant.step_count, self.published_step)
        if action == ENGAGE:
            sim.engage_brake()
            self.events.brakes_engaged(self.brakes.reason)
        elif action == RELEASE:
            sim.release_brake()
            self.events.brakes_released(self.brakes.reason)
            self.brakes.released()
        report = self.plant.step(self.command_nm)
        if report.any_clamped and not report.braked:
            joints = [name for name, hit in zip(sim.joint_names, report.clamped) if hit]
            self.events.clamped(joints, self.command_nm, sim.applied_torque_nm)

    def step_ahead(self) -> None:
        """The steps to the next state."""
        for _ in range(self.steps_per_publish):
            self.step()

    def lockstep_check(self) -> str | None:
        """Lockstep, called periodically: :data:`PUBLISH` when an answer held by ``paused``
        has been stepped, :data:`PUBLISH_AGAIN` when the state last published waited
        ``lockstep_timeout_s`` for its answer, else None."""
        if self.resume_due:
            self.resume_due = False
            if self.answered and not self.paused:
                self.step_ahead()
                return PUBLISH
        if self.waiting_since is None or self.clock() - self.waiting_since < self.lockstep_timeout_s:
            return None
        if not self.paused:
            self.events.lockstep_timeout(self.sim_time_s)
        return PUBLISH_AGAIN

    def realtime_deadline(self) -> str | None:
        """Real time, at a deadline of :attr:`pacer`: the steps it is due; :data:`PUBLISH`
        when a state newer than the one last published is there."""
        plan = self.pacer.plan(self.plant.step_count)
        if plan.lag_s is not None:
            self.events.realtime_lag(plan.lag_s)
        if plan.dropped_states:
            self.events.states_dropped(plan.dropped_states)
        while self.plant.step_count < plan.target_step:
            self.step()
        return PUBLISH if self.plant.step_count > self.published_step else None

    # ------------------------------------------------------------------ states
    def state_out(self, clock_listened: bool) -> tuple[np.ndarray, np.ndarray, bool]:
        """The state of the current step goes out: (position_rad, velocity_rad_per_s, with
        /clock); ``clock_listened``: someone subscribes to /clock. Then :meth:`state_sent`."""
        step = self.plant.step_count
        self.brakes.state_published(step, self.published_step)
        self.published_step = step
        self.answered = False
        self.pacer.published(step, self.pacer.clock())
        sim = self.sim
        if self.encoder is None:
            position, velocity = sim.q_rad, sim.qd_rad_per_s
        else:
            position, velocity = self.encoder.measure(sim.q_rad)
        with_clock = clock_listened and step >= self.next_clock_step
        if with_clock:
            self.next_clock_step = (step // self.clock_steps + 1) * self.clock_steps
        return position, velocity, with_clock

    def state_sent(self) -> None:
        """A state (new, or the last one again) went out: lockstep waits for its answer from now."""
        if self.lockstep:
            self.waiting_since = self.clock()

    def snapshot(self) -> SimSnapshot:
        """The plant's state the diagnostics report shows beside the counts."""
        sim, inputs, brakes = self.sim, self.plant.inputs, self.brakes
        return SimSnapshot(
            "lockstep" if self.lockstep else "realtime", self.sim_time_s, sim.braked, brakes.reason,
            brakes.timed_out, brakes.command_age_s(self.plant.step_count, self.dt_ns), self.paused, len(inputs),
            inputs.late, inputs.max_lateness_ns * 1e-9, sim.external_wrench_bodies,
            sim.external_joint_torques_nm.tolist())
