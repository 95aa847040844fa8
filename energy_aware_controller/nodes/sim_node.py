"""``sim``: the MuJoCo plant of the arm as a ROS 2 node (headless, optional viewer).

Topics (relative names, so namespaces and remapping work):

* publishes ``joint_states`` (sensor_msgs/JointState; reliable, keep last 10, so both
  reliable and sensor-data (best-effort) subscribers connect): name, position,
  velocity, effort = applied joint torque (motor torque; while braked the torque the
  brakes hold); stamp = sim time. Every ``publish_every_n_steps`` steps, written into a
  preallocated CDR buffer.
* publishes ``/clock`` (rosgraph_msgs/Clock) right after a joint state, with its time,
  once every ``clock_period_s`` of sim time (default 0.01 s: 100 Hz, so nodes on sim
  time see it advance in 10 ms steps; 0 = with every joint state). Each /clock costs
  every ``use_sim_time`` node a message (~80 µs of CPU in rclpy), so not every step
  by default. Skipped while nobody subscribes.
* publishes ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every
  ``diagnostics_period_s`` of wall time: OK; WARN when commands were clamped or
  refused, lockstep steps timed out, real time was not kept, or the brakes are on
  waiting for the first command; ERROR while braked because commands stopped.
* subscribes ``effort_commands`` (std_msgs/Float64MultiArray, best effort so any
  publisher connects; taken as CDR bytes, serialized_messages.py): one torque per joint
  in ``joint_names`` order. Wrong length or non-finite values: refused
  (throttled log line naming the problem), the last valid command stays. Beyond the
  torque limits: clamped, reported in log and diagnostics.
* subscribes ``external_wrench`` (geometry_msgs/WrenchStamped, reliable):
  ``header.frame_id`` names the body (link); force and torque in the world frame, the
  torque about the body origin. Rule: a wrench acts from its arrival until the next
  message for the same body replaces it; an all-zero wrench clears that body. Wrenches
  on different bodies add up.
* subscribes ``external_joint_torques`` (std_msgs/Float64MultiArray, reliable): one
  torque per joint in ``joint_names`` order, added to the motors' torques from its
  arrival until the next message replaces it (all zeros clears).

Clock modes (``clock_mode``):

* ``realtime``: paced by the wall clock (steady clock): a state every
  ``publish_every_n_steps · timestep_s``. The first valid command after a state takes
  the steps to the next state at once, as soon as it arrives; the deadline then only
  publishes that state (so states go out on time, without the physics' run time in
  front of them). With no command by the deadline the steps are taken then, with the
  last valid command. A later command (a second one, or one that arrives once the
  next steps are taken) is kept as the last valid command and drives the steps after
  the next state if no newer one comes; wrenches and joint torques that arrive once
  the steps are taken act from the next ones. A state published late does not make the
  next one early: states go out at least 0.9 periods apart, so the sim makes up a late
  publish by at most a tenth of a period per state (a robot's cycle does not shorten
  to make up for a late one, and the controller keeps nearly a whole period to
  answer). More than a step behind it catches up, publishing only the newest state of
  the steps it takes at once (an older one would be stale before anyone read it); more
  than 0.1 s behind it gives up and reports it.
* ``lockstep``: after publishing a state the sim waits for a command that arrives after
  that publish, then immediately takes the next ``publish_every_n_steps`` steps with it
  and publishes again. With no valid command within ``lockstep_timeout_s`` of wall
  time it steps with the last valid command (throttled warning). The loop then runs
  as fast as sim and controller allow, deterministically.

Command timeout and brakes: the arm starts braked (holding ``initial_positions_rad``)
until the first valid command. When the states published since the last valid command
have shown ``command_timeout_s`` of sim time without an answer, the brakes engage and
hold the current position (a real arm's reaction to lost commands), logged and
reported as ERROR; the next valid command releases them. Each unanswered state counts
at most one publish period, so the steps the real-time sim takes at once to catch up
after it was itself descheduled count as one period: a stalled sim is not a silent
controller (its answer may be waiting in the queue).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..core.errors import ConfigError, InputError
from ..description import resolve_urdf
from ..sim.mujoco_plant import PlantOptions
from ..sim.command_delay import CommandDelay
from ..sim.encoder_model import EncoderModel
from ..sim.input_schedule import InputSchedule
from ..sim.simulation import Simulation
from ..node_parameters.sim import CLOCK_MODES, RENAMED_PARAMETERS, SIM_PARAMETERS
from .node_support import Throttle, contained, run_node
from .parameters import declare_specs
from .serialized_messages import (ClockWriter, JointStateWriter, read_float64_array_with_label, serialize_diagnostic_array,
                                  stamp_from_label)

_REALTIME_MAX_LAG_S = 0.1
# real time: how much earlier than a deadline the executor's timed wait ends (then the
# rest is waited out on the clock); starts here, follows how late the waits return
_WAKE_EARLY_START_S = 100e-6
_WAKE_EARLY_MAX_S = 300e-6
_WAKE_EARLY_UP, _WAKE_EARLY_DOWN = 0.2, 0.01
# real time: states go out at least this many periods apart (a late one delays the next)
_MIN_PUBLISH_INTERVAL_PERIODS = 0.9
_NEVER_DONE = Future()

# keep last 2000: a reliable subscriber that falls behind (a recorder on a busy machine, for
# up to ~1 s at a lockstep rate of 2 kHz) can still be repaired; with 10 it lost every state
# older than the last 10 (the recorder counted them lost). Readers that keep up never see it.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                       reliability=ReliabilityPolicy.RELIABLE)
# best effort: any publisher connects; keep last 10: every command is looked at (a bad one gets
# its log line even when a good one follows at once)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
# reliable, keep all: inputs sent ahead of their stamps arrive in bursts (a whole experiment's
# pushes before it starts), none may be dropped while the executor is busy
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class SimNodeConfig:
    """The node's parameters, validated (``node_parameters/sim.py`` gives units and ranges)."""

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


class SimNode(Node):
    """The simulated arm over ROS (see module docstring)."""

    def __init__(self):
        super().__init__("sim")
        self.config = self._read_parameters()
        urdf = resolve_urdf(self.config.robot_description_file)
        self.sim = Simulation.from_urdf(urdf, self.config.plant_options, self.config.joint_names)
        self.sim.reset(self.config.initial_positions_rad)
        self.sim.engage_brake()
        self._n = self.sim.n_joints
        self._lockstep = self.config.clock_mode == "lockstep"
        self._steps_per_publish = self.config.publish_every_n_steps
        self._dt_ns = int(round(self.config.timestep_s * 1e9))
        self._log = self.get_logger()
        self._throttle = Throttle()

        self._step_count = 0
        self._published_step = 0  # the step count of the last state published
        self._command_nm = np.zeros(self._n)
        self._command_step: int | None = None  # step count when the last valid command came
        self._timeout_steps = int(np.floor(self.config.command_timeout_s / self.config.timestep_s))
        # sim time (steps) shown in states published since the last valid command, each state
        # counting at most one period; None: a command came after the last state published
        self._unanswered_steps: int | None = None
        self._brake_reason = "waiting for the first command"
        self._waiting_since: float | None = None  # lockstep: wall time of the last publish
        self._stats = _Stats()
        self._latency = {"states": [], "commands": []} if self.config.latency_log_file else None
        self._delay = CommandDelay(self._n, self.config.command_delay_steps)
        self._encoder = (EncoderModel(self.config.encoder_resolution_rad,
                                      self._steps_per_publish * self.config.timestep_s)
                         if self.config.encoder_resolution_rad > 0.0 else None)
        self._inputs = InputSchedule()
        self._answered = False  # lockstep: an answer to the state last published has come
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # per step: serialized into preallocated buffers (serialized_messages.py)
        self._state_writer = JointStateWriter(self.sim.joint_names)
        self._clock_writer = ClockWriter()
        self._clock_subscribers = 0  # kept by the matched events: /clock only while someone listens
        self._clock_steps = max(1, int(round(self.config.clock_period_s / self.config.timestep_s)))
        self._next_clock_step = 0  # the step count from which the next state also goes out as /clock
        self._state_pub = self.create_publisher(JointState, "joint_states", STATE_QOS)
        self._clock_pub = self.create_publisher(Clock, self.config.clock_topic, CLOCK_QOS,
                                                event_callbacks=PublisherEventCallbacks(matched=self._on_clock_matched))
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Float64MultiArray, "effort_commands", self._on_command, COMMAND_QOS, raw=True)
        self.create_subscription(WrenchStamped, "external_wrench", self._on_wrench, EVENT_QOS)
        self.create_subscription(Float64MultiArray, "external_joint_torques",
                                 self._on_joint_torques, EVENT_QOS)
        # wall-time timers on the steady clock, the one the real-time pacing counts with
        # (a system clock that is stepped or slewed would shift them against it)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._diagnostics_due = False
        self._last_command_wall: float | None = None
        self.create_timer(self.config.diagnostics_period_s, self._on_diagnostics_timer, clock=steady)

        self._viewer = None
        if self.config.viewer:
            self._open_viewer()
        self._resume_due = False
        self._last_state_bytes = b""
        self._wall_start = time.monotonic()
        self._steps_at_wall_start = 0
        self._last_publish_wall = self._wall_start
        if self._lockstep:
            self.create_timer(max(self.config.lockstep_timeout_s / 4.0, 0.001), self._check_lockstep_timeout,
                              clock=steady)
            self._publish_state()
        else:
            self._publish_state()
        self._wake_early_s = _WAKE_EARLY_START_S
        self._stopping = False
        self._log.info(
            f"simulating {urdf.name} ({self._n} joints {list(self.sim.joint_names)}), "
            f"{self.config.clock_mode}, dt={self.config.timestep_s} s, publishing every "
            f"{self._steps_per_publish} step(s), /clock every {self._clock_steps} step(s); "
            "brakes on until the first effort command")

    # ------------------------------------------------------------------ parameters
    def _read_parameters(self) -> SimNodeConfig:
        values = declare_specs(self, SIM_PARAMETERS, RENAMED_PARAMETERS)
        self._paused = bool(values["paused"])  # lockstep: sim time held; the one runtime parameter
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

    # ------------------------------------------------------------------ inputs
    def _on_clock_matched(self, info) -> None:
        self._clock_subscribers = info.current_count

    @contained
    def _on_command(self, raw: bytes) -> None:
        received = time.perf_counter()
        try:
            parsed = read_float64_array_with_label(raw)
            if parsed is None:  # not little-endian CDR: rclpy reads it
                message = deserialize_message(raw, Float64MultiArray)
                parsed = (np.asarray(message.data, dtype=float),
                          message.layout.dim[0].label if message.layout.dim else None)
            command, label = parsed
            answers_ns = stamp_from_label(label) if label else None
        except ValueError as exc:
            self._stats.refused += 1
            self._stats.last_refusal = "malformed message"
            line = self._throttle("command-bytes", f"effort_commands refused: {exc}; keeping the last command")
            if line:
                self._log.error(line)
            return
        if command.shape != (self._n,):
            self._stats.refused += 1
            self._stats.last_refusal = f"wrong length {command.size}"
            line = self._throttle(
                "command-length",
                f"effort_commands refused: {command.size} values, expected {self._n} "
                f"(joints {list(self.sim.joint_names)}); keeping the last command")
            if line:
                self._log.error(line)
            return
        if not np.isfinite(command).all():
            self._stats.refused += 1
            self._stats.last_refusal = "non-finite value"
            line = self._throttle(
                "command-finite",
                f"effort_commands refused: non-finite value in {command.tolist()}; "
                "keeping the last command")
            if line:
                self._log.error(line)
            return
        if self._lockstep and answers_ns is not None and answers_ns != self._published_step * self._dt_ns:
            # an answer to an older state (late, or repeated): the state it answers is gone
            self._stats.stale_answers += 1
            return
        if self._lockstep and self._answered:
            self._stats.extra_answers += 1  # a second answer to the same state: the first one counts
            return
        self._command_nm = command
        self._command_step = self._step_count
        self._unanswered_steps = None
        if self._latency is not None:
            self._latency["commands"].append(received)
        self._last_command_wall = time.monotonic()
        if self._lockstep:
            self._answered = True
            if self._waiting_since is not None and not self._paused:
                self._advance()
        elif self._step_count == self._published_step:
            self._step_ahead()
        if self._diagnostics_due:  # in the slack before the next step or command
            self._diagnostics_due = False
            self._publish_diagnostics()

    @contained
    def _on_diagnostics_timer(self) -> None:
        """While commands flow, /diagnostics goes out right after the next one is handled
        (from the timer it would often hold up the step or the command due meanwhile);
        otherwise, or if no command came since, from here."""
        flowing = (self._last_command_wall is not None
                   and time.monotonic() - self._last_command_wall < self.config.diagnostics_period_s)
        if flowing and not self._diagnostics_due:
            self._diagnostics_due = True
        else:
            self._diagnostics_due = False
            self._publish_diagnostics()

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name != "paused":
                continue
            if not isinstance(parameter.value, bool):
                return SetParametersResult(successful=False, reason=f"paused must be true or false, got "
                                                                    f"{parameter.value!r}")
            if not self._lockstep and parameter.value:
                return SetParametersResult(successful=False, reason="paused works in clock_mode lockstep only")
            self._paused = parameter.value
            self._log.info("paused: sim time held" if self._paused else "running")
            if not self._paused and self._lockstep and self._answered and self._waiting_since is not None:
                self._resume_due = True
        return SetParametersResult(successful=True)

    def _schedule(self, stamp, kind: str, body: str = "", values=()) -> None:
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if not self._inputs.add(self._step_count * self._dt_ns, stamp_ns, kind, body, values):
            raise InputError(f"{len(self._inputs)} inputs already wait for their stamps (stamped far ahead?)")

    @contained
    def _on_wrench(self, msg: WrenchStamped) -> None:
        body = msg.header.frame_id
        force = (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z)
        torque = (msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z)
        try:
            if not body:
                raise InputError("header.frame_id is empty: it must name the body to push")
            self.sim.body_id(body)
            if self.sim.body_id(body) == 0:
                raise InputError(f"body {body!r} is the world and cannot be pushed")
            if not np.all(np.isfinite(force + torque)):
                raise InputError(f"force {force} and torque {torque} on {body!r} must be finite")
            self._schedule(msg.header.stamp, "wrench", body, force + torque)
        except InputError as exc:
            line = self._throttle(
                "wrench",
                f"external_wrench refused: {exc}")
            if line:
                self._log.error(line)
            return
        line = self._throttle(
            f"wrench-ok-{body}",
            f"external wrench on {body}: force {force} N, torque {torque} N m (world, at origin)")
        if line:
            self._log.info(line)

    @contained
    def _on_joint_torques(self, msg: Float64MultiArray) -> None:
        try:
            values = np.asarray(msg.data, dtype=float)
            if values.shape != (self._n,):
                raise InputError(f"external joint torques must have {self._n} values, got {values.size}: "
                                 f"{list(msg.data)!r}")
            if not np.all(np.isfinite(values)):
                raise InputError(f"external joint torques must be finite, got {values.tolist()!r}")
            stamp_ns = 0
            if msg.layout.dim:
                try:
                    stamp_ns = stamp_from_label(msg.layout.dim[0].label) or 0
                except ValueError as exc:
                    raise InputError(str(exc)) from None
            sec, nanosec = divmod(stamp_ns, 1_000_000_000)
            self._schedule(_Stamp(sec, nanosec), "joint_torques", values=values)
        except InputError as exc:
            line = self._throttle(
                "joint-torques",
                f"external_joint_torques refused: {exc}")
            if line:
                self._log.error(line)
            return
        line = self._throttle(
            "joint-torques-ok",
            f"external joint torques {list(msg.data)} N m")
        if line:
            self._log.info(line)

    # ------------------------------------------------------------------ stepping
    def _step_once(self) -> None:
        sim = self.sim
        # only sim time shown to the controller in states counts, at most a period per state
        # (module docstring): steps taken at once to catch up count as one period
        stale = (self._command_step is None
                 or (self._unanswered_steps is not None
                     and self._unanswered_steps + min(self._step_count - self._published_step,
                                                      self._steps_per_publish) >= self._timeout_steps))
        if stale and not sim.braked:
            self._brake_reason = (f"no effort command for {self.config.command_timeout_s} s "
                                  "(command timeout)")
            self._stats.command_timeouts += 1
            sim.engage_brake()
            self._log.error(f"{self._brake_reason}: brakes engaged, holding position")
        elif not stale and sim.braked:
            sim.release_brake()
            self._log.info(f"effort commands received: brakes released (were on: {self._brake_reason})")
            self._brake_reason = ""
        if len(self._inputs):
            for item in self._inputs.pop_due(self._step_count * self._dt_ns):
                if item.kind == "wrench":
                    sim.set_external_wrench(item.body, item.values[:3], item.values[3:])
                else:
                    sim.set_external_joint_torques(item.values)
        report = sim.step(self._delay.push(self._command_nm))
        self._step_count += 1
        if report.any_clamped and not report.braked:
            self._stats.clamped_steps += 1
            joints = [name for name, hit in zip(sim.joint_names, report.clamped) if hit]
            self._stats.clamped_joints.update(joints)
            line = self._throttle(
                "clamped",
                f"effort command clamped to the torque limits on {joints}: "
                f"commanded {self._command_nm.round(3).tolist()} N m, "
                f"applied {sim.applied_torque_nm.round(3).tolist()} N m")
            if line:
                self._log.warn(line)

    def _advance(self) -> None:
        for _ in range(self._steps_per_publish):
            self._step_once()
        self._publish_state()

    @contained
    def _check_lockstep_timeout(self) -> None:
        if self._resume_due:
            self._resume_due = False
            if self._answered and not self._paused:
                self._advance()
                return
        if self._waiting_since is None:
            return
        waited_s = time.monotonic() - self._waiting_since
        if waited_s < self.config.lockstep_timeout_s:
            return
        if not self._paused:
            self._stats.lockstep_timeouts += 1
            line = self._throttle(
                "lockstep-timeout",
                f"lockstep: no answer within {self.config.lockstep_timeout_s} s to the state at sim time "
                f"{self._sim_time_s():.3f} s; publishing it again (sim time waits for the answer)")
            if line:
                self._log.warn(line)
        self._publish_state(again=True)

    def spin_slice(self, executor, seconds: float) -> None:
        """Run the executor for ``seconds``; in real time, step on the wall clock's deadlines.

        The step is not an rclpy timer: its timer thread wakes, queues the callback and
        wakes the executor, two wake-ups per period that each come late on this VM.
        Here the executor waits for events until just before the next deadline (by
        ``_wake_early_s``, learnt from how late its timed waits return), and the last
        few tens of µs are waited out on the steady clock, so states go out on time.
        """
        if self._lockstep:
            executor.spin_until_future_complete(_NEVER_DONE, timeout_sec=seconds)
            return
        end = time.monotonic() + seconds
        while not self._stopping:
            now = time.monotonic()
            if now >= end:
                return
            deadline = self.next_publish_deadline()
            wait = deadline - now - self._wake_early_s
            if wait > 0.0:
                executor.spin_once(timeout_sec=min(wait, end - now))
                late = time.monotonic() - (now + wait)
                if late > 0.0:  # the wait returned late (an event returns it early)
                    # fast up, slow down: a high percentile of the lateness, not its mean
                    gain = _WAKE_EARLY_UP if late > self._wake_early_s else _WAKE_EARLY_DOWN
                    self._wake_early_s += gain * (min(late, _WAKE_EARLY_MAX_S) - self._wake_early_s)
                continue
            while time.monotonic() < deadline:
                pass
            self._realtime_tick()

    def request_stop(self) -> None:
        """SIGINT/SIGTERM (node_support.run_node): no more steps, so that the controller
        stopping at the same moment does not make the brakes engage (and log an error)."""
        self._stopping = True

    def next_publish_deadline(self) -> float:
        """Real time: when the next state is due (steady clock, s): on the grid of periods
        from the start, but at least 0.9 periods after the last publish (a late state does
        not make the next one early; see the module docstring)."""
        period_s = self._steps_per_publish * self.config.timestep_s
        grid = self._wall_start + (self._published_step - self._steps_at_wall_start) * self.config.timestep_s \
            + period_s
        return max(grid, self._last_publish_wall + _MIN_PUBLISH_INTERVAL_PERIODS * period_s)

    def _step_ahead(self) -> None:
        """Real time: the first valid command after a publish takes the steps to the next
        state at once; the deadline then only publishes it (see the module docstring)."""
        for _ in range(self._steps_per_publish):
            self._step_once()

    @contained
    def _realtime_tick(self) -> None:
        # every tick publishes the state of at least one period, more steps only when a
        # whole step more is overdue (a deadline was missed): counting steps by the wall
        # clock alone made a tick that ran a little early do nothing and the next one take
        # two. Steps already taken ahead (on the command) count.
        n = self._steps_per_publish
        overdue = int((time.monotonic() - self._wall_start) / self.config.timestep_s)
        ahead = self._step_count - self._published_step
        due = max(overdue - (self._step_count - self._steps_at_wall_start), n - ahead)
        max_steps = int(_REALTIME_MAX_LAG_S / self.config.timestep_s)
        if due > max_steps:
            self._stats.realtime_overruns += 1
            line = self._throttle(
                "realtime-lag",
                f"realtime: {due * self.config.timestep_s:.3f} s behind the wall clock; "
                "skipping ahead (the machine is too slow for real time)")
            if line:
                self._log.warn(line)
            self._wall_start = time.monotonic()
            self._steps_at_wall_start = self._published_step
            due = n - ahead
        # catching up, the steps taken at once are published as one state, the newest: an
        # older one would be stale before anyone read it (and its answer late)
        target = self._step_count + due
        target += -target % n  # states go out every n steps
        self._stats.dropped_states += max(0, (target - self._published_step) // n - 1)
        while self._step_count < target:
            self._step_once()
        if self._step_count > self._published_step:
            self._publish_state()

    # ------------------------------------------------------------------ outputs
    def _sim_time_s(self) -> float:
        return self._step_count * self._dt_ns * 1e-9

    def _publish_state(self, again: bool = False) -> None:
        """The state of the current step; ``again``: the same state once more (lockstep,
        no answer yet), the same bytes, and /clock with it for nodes that joined since."""
        sec, nanosec = divmod(self._step_count * self._dt_ns, 1_000_000_000)
        if again:
            self._state_pub.publish(self._last_state_bytes)
            if self._clock_subscribers:
                self._clock_pub.publish(self._clock_writer.serialize(sec, nanosec))
            self._waiting_since = time.monotonic()
            return
        if self._unanswered_steps is None:
            self._unanswered_steps = 0  # the first state since the last command: its time starts now
        else:
            self._unanswered_steps += min(self._step_count - self._published_step, self._steps_per_publish)
        self._published_step = self._step_count
        self._answered = False
        sim = self.sim
        self._last_publish_wall = time.monotonic()
        if self._encoder is None:
            position, velocity = sim.q_rad, sim.qd_rad_per_s
        else:
            position, velocity = self._encoder.measure(sim.q_rad)
        self._last_state_bytes = self._state_writer.serialize(sec, nanosec, position, velocity,
                                                              sim.applied_torque_nm)
        self._state_pub.publish(self._last_state_bytes)
        if self._latency is not None:
            self._latency["states"].append(time.perf_counter())
        # after the state (the controller answers the state, not the clock), and only
        # while someone listens
        if self._clock_subscribers and self._step_count >= self._next_clock_step:
            self._clock_pub.publish(self._clock_writer.serialize(sec, nanosec))
            self._next_clock_step = (self._step_count // self._clock_steps + 1) * self._clock_steps
        if self._lockstep:
            self._waiting_since = time.monotonic()
        if self._viewer is not None:
            self._sync_viewer()

    @contained
    def _publish_diagnostics(self) -> None:
        # the matched events keep this; refreshed here too in case an executor misses one
        self._clock_subscribers = self._clock_pub.get_subscription_count()
        stats, self._stats = self._stats, _Stats()
        now = time.monotonic()
        wall_s = now - stats.wall_start
        sim_s = self._sim_time_s() - stats.sim_start_s if stats.sim_start_s is not None else 0.0
        rtf = sim_s / wall_s if wall_s > 0 else 0.0
        self._stats.sim_start_s = self._sim_time_s()
        self._stats.wall_start = now
        problems = []
        level = DiagnosticStatus.OK
        if self.sim.braked:
            problems.append(f"braked: {self._brake_reason}")
            timed_out = self._command_step is not None
            level = max(level, DiagnosticStatus.ERROR if timed_out else DiagnosticStatus.WARN)
        for count, text in ((stats.clamped_steps, f"clamped {stats.clamped_steps} steps on "
                             f"{sorted(stats.clamped_joints)}"),
                            (stats.refused, f"refused {stats.refused} commands ({stats.last_refusal})"),
                            (stats.lockstep_timeouts, f"{stats.lockstep_timeouts} lockstep timeouts"),
                            (stats.realtime_overruns, "fell behind real time"),
                            (stats.dropped_states, f"dropped {stats.dropped_states} states catching up with "
                             "real time")):
            if count:
                problems.append(text)
                level = max(level, DiagnosticStatus.WARN)
        if stats.command_timeouts:
            level = DiagnosticStatus.ERROR
        command_age = ("never" if self._command_step is None else
                       f"{(self._step_count - self._command_step) * self._dt_ns * 1e-9:.4f}")
        values = {
            "clock_mode": self.config.clock_mode,
            "sim_time_s": f"{self._sim_time_s():.6f}",
            "real_time_factor": f"{rtf:.3f}",
            "braked": str(self.sim.braked),
            "command_age_s": command_age,
            "clamped_steps": str(stats.clamped_steps),
            "clamped_joints": ",".join(sorted(stats.clamped_joints)),
            "refused_commands": str(stats.refused),
            "lockstep_timeouts": str(stats.lockstep_timeouts),
            "stale_answers": str(stats.stale_answers),
            "extra_answers": str(stats.extra_answers),
            "paused": str(self._paused),
            "pending_inputs": str(len(self._inputs)),
            "late_inputs": str(self._inputs.late),
            "max_input_lateness_s": f"{self._inputs.max_lateness_ns * 1e-9:.4f}",
            "command_timeouts": str(stats.command_timeouts),
            "dropped_states": str(stats.dropped_states),
            "external_wrench_bodies": ",".join(self.sim.external_wrench_bodies),
            "external_joint_torques_nm": str(self.sim.external_joint_torques_nm.tolist()),
        }
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        self._diag_pub.publish(serialize_diagnostic_array(sec, nanosec, [
            (level, "sim: MuJoCo plant", "; ".join(problems) if problems else "running", "mujoco", values)]))

    # ------------------------------------------------------------------ viewer
    def _open_viewer(self) -> None:
        problem = display_problem()
        if problem:
            self._log.warn(f"viewer requested but unavailable ({problem}); running headless")
            return
        try:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
            self._viewer_last_sync = 0.0
        except Exception as exc:  # no display, no GL: stay headless
            self._viewer = None
            self._log.error(f"viewer requested but unavailable ({exc}); running headless")

    def _sync_viewer(self) -> None:
        now = time.monotonic()
        if now - self._viewer_last_sync < 1.0 / 30.0:
            return
        self._viewer_last_sync = now
        if not self._viewer.is_running():
            self._log.info("viewer closed; running headless")
            self._viewer = None
            return
        self._viewer.sync()

    def destroy_node(self) -> None:
        if self._latency is not None:
            with open(self.config.latency_log_file, "w") as handle:
                json.dump(self._latency, handle)
            self._latency = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        super().destroy_node()


@dataclass(frozen=True)
class _Stamp:
    sec: int
    nanosec: int


def display_problem() -> str:
    """Why the MuJoCo viewer cannot open here ('' if it can): GLFW is tried first, because
    MuJoCo's own failure to initialise it ends the process before Python sees an error."""
    try:
        import glfw
    except ImportError as exc:
        return f"no GLFW: {exc}"
    import warnings

    with warnings.catch_warnings(record=True) as caught:  # glfw reports its errors as warnings
        warnings.simplefilter("always")
        try:
            ok = glfw.init()
        except Exception as exc:  # noqa: BLE001 - any GLFW failure means no viewer
            return f"could not initialize GLFW: {exc}"
    if not ok:
        details = "; ".join(str(w.message) for w in caught)
        return "could not initialize GLFW" + (f": {details}" if details else " (no display?)")
    glfw.terminate()
    return ""


class _Stats:
    """What happened since the last diagnostics message."""

    def __init__(self):
        self.wall_start = time.monotonic()
        self.sim_start_s: float | None = 0.0
        self.clamped_steps = 0
        self.clamped_joints: set[str] = set()
        self.refused = 0
        self.last_refusal = ""
        self.lockstep_timeouts = 0
        self.command_timeouts = 0
        self.realtime_overruns = 0
        self.stale_answers = 0
        self.extra_answers = 0
        self.dropped_states = 0  # real time: states computed while catching up but not published


def main(args=None) -> int:
    return run_node(SimNode, "sim", args)


if __name__ == "__main__":
    raise SystemExit(main())
