"""``sim``: the MuJoCo plant of the arm as a ROS 2 node (headless, optional viewer), an adapter.

The node turns messages into plain values and back; the plant and its policies are
ROS-free: the plant's side of each step (inputs due by their stamps, the command delay,
the physics step) is :class:`..sim.plant_stepper.PlantStepper`, the one the in-process
closed loop steps; the encoder model :class:`..sim.encoder_model.EncoderModel`;
real-time pacing :mod:`..sim.realtime_pacer`; the command timeout and brakes
:mod:`..sim.command_timeout`; the diagnostics' levels :mod:`..sim.sim_diagnostics`; the
parameters :mod:`..node_parameters.sim` (validated by :mod:`.sim_parameters`).

Topics, parameters, the clock modes (``realtime``, ``lockstep``) and the brakes:
README.md, section "`sim`".
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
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

from ..core.errors import InputError
from ..description import resolve_urdf
from ..sim.command_timeout import ENGAGE, RELEASE, CommandTimeout
from ..sim.encoder_model import EncoderModel
from ..sim.plant_stepper import PlantStepper
from ..sim.realtime_pacer import RealtimePacer
from ..sim.sim_diagnostics import SimDiagnostics, SimSnapshot
from ..sim.simulation import Simulation
from ..sim.viewer import SimViewer
from .node_support import Throttle, contained, run_node
from ..ros_wire.per_tick_messages import (ClockWriter, JointStateWriter, read_float64_array_with_label,
                                         serialize_diagnostic_array, stamp_from_label)
from .sim_parameters import SimNodeConfig, read_sim_parameters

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


class SimNode(Node):
    """The simulated arm over ROS (see module docstring)."""

    _step_count = property(lambda self: self._plant.step_count)
    _stats = property(lambda self: self._diagnostics.stats, doc="the counts of this diagnostics period")

    def __init__(self):
        super().__init__("sim")
        self.config: SimNodeConfig
        self.config, self._paused = read_sim_parameters(self)  # paused: the one runtime parameter
        urdf = resolve_urdf(self.config.robot_description_file)
        self.sim = Simulation.from_urdf(urdf, self.config.plant_options, self.config.joint_names)
        self.sim.reset(self.config.initial_positions_rad)
        self.sim.engage_brake()
        self._plant = PlantStepper(self.sim, self.config.command_delay_steps)
        self._n = self.sim.n_joints
        self._lockstep = self.config.clock_mode == "lockstep"
        self._steps_per_publish = self.config.publish_every_n_steps
        self._dt_ns = self._plant.dt_ns
        self._log = self.get_logger()
        self._throttle = Throttle()

        self._published_step = 0  # the step count of the last state published
        self._command_nm = np.zeros(self._n)
        self._brakes = CommandTimeout(self.config.command_timeout_s, self.config.timestep_s, self._steps_per_publish)
        self._waiting_since: float | None = None  # lockstep: wall time of the last publish
        self._diagnostics = SimDiagnostics()
        self._latency = {"states": [], "commands": []} if self.config.latency_log_file else None
        self._encoder = (EncoderModel(self.config.encoder_resolution_rad,
                                      self._steps_per_publish * self.config.timestep_s)
                         if self.config.encoder_resolution_rad > 0.0 else None)
        self._answered = False  # lockstep: an answer to the state last published has come
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # per step: serialized into preallocated buffers (ros_wire/per_tick_messages.py)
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

        self._viewer = (SimViewer.open(self.sim.model, self.sim.data, self._log.info, self._log.warn, self._log.error)
                        if self.config.viewer else None)
        self._resume_due = False
        self._last_state_bytes = b""
        self._pacer = RealtimePacer(self.config.timestep_s, self._steps_per_publish)
        if self._lockstep:
            self.create_timer(max(self.config.lockstep_timeout_s / 4.0, 0.001), self._check_lockstep_timeout,
                              clock=steady)
        self._publish_state()
        self._stopping = False
        self._log.info(
            f"simulating {urdf.name} ({self._n} joints {list(self.sim.joint_names)}), "
            f"{self.config.clock_mode}, dt={self.config.timestep_s} s, publishing every "
            f"{self._steps_per_publish} step(s), /clock every {self._clock_steps} step(s); "
            "brakes on until the first effort command")

    # ------------------------------------------------------------------ inputs
    def _on_clock_matched(self, info) -> None:
        self._clock_subscribers = info.current_count

    def _refuse_command(self, key: str, reason: str, text: str) -> None:
        self._stats.refused += 1
        self._stats.last_refusal = reason
        line = self._throttle(key, f"effort_commands refused: {text}; keeping the last command")
        if line:
            self._log.error(line)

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
            return self._refuse_command("command-bytes", "malformed message", str(exc))
        if command.shape != (self._n,):
            return self._refuse_command("command-length", f"wrong length {command.size}",
                                        f"{command.size} values, expected {self._n} "
                                        f"(joints {list(self.sim.joint_names)})")
        if not np.isfinite(command).all():
            return self._refuse_command("command-finite", "non-finite value",
                                        f"non-finite value in {command.tolist()}")
        if self._lockstep and answers_ns is not None and answers_ns != self._published_step * self._dt_ns:
            # an answer to an older state (late, or repeated): the state it answers is gone
            self._stats.stale_answers += 1
            return
        if self._lockstep and self._answered:
            self._stats.extra_answers += 1  # a second answer to the same state: the first one counts
            return
        self._command_nm = command
        self._brakes.command_received(self._step_count)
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
        if not self._plant.inputs.add(self._plant.time_ns, stamp_ns, kind, body, values):
            raise InputError(f"{len(self._plant.inputs)} inputs already wait for their stamps (stamped far ahead?)")

    @contained
    def _on_wrench(self, msg: WrenchStamped) -> None:
        body = msg.header.frame_id
        force = (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z)
        torque = (msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z)
        try:
            if not body:
                raise InputError("header.frame_id is empty: it must name the body to push")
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
        action = self._brakes.before_step(sim.braked, self._step_count, self._published_step)
        if action == ENGAGE:
            self._stats.command_timeouts += 1
            sim.engage_brake()
            self._log.error(f"{self._brakes.reason}: brakes engaged, holding position")
        elif action == RELEASE:
            sim.release_brake()
            self._log.info(f"effort commands received: brakes released (were on: {self._brakes.reason})")
            self._brakes.released()
        report = self._plant.step(self._command_nm)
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
        self._step_ahead()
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
        """Run the executor for ``seconds``; in real time, step on the pacer's deadlines.

        The step is not an rclpy timer: its timer thread wakes, queues the callback and
        wakes the executor, two wake-ups per period that each come late. The executor
        waits for events until just before the next deadline and the pacer waits out the
        rest (:meth:`..sim.realtime_pacer.RealtimePacer.run`), so states go out on time.
        """
        if self._lockstep:
            executor.spin_until_future_complete(_NEVER_DONE, timeout_sec=seconds)
            return
        self._pacer.run(lambda timeout_s: executor.spin_once(timeout_sec=timeout_s), seconds,
                        self._realtime_tick, lambda: self._stopping)

    def request_stop(self) -> None:
        """SIGINT/SIGTERM (node_support.run_node): no more steps, so that the controller
        stopping at the same moment does not make the brakes engage (and log an error)."""
        self._stopping = True

    def _step_ahead(self) -> None:
        """The steps to the next state (real time: at once on the first valid command after a
        publish; the deadline then only publishes it, see the module docstring)."""
        for _ in range(self._steps_per_publish):
            self._step_once()

    @contained
    def _realtime_tick(self) -> None:
        plan = self._pacer.plan(self._step_count)
        if plan.lag_s is not None:
            self._stats.realtime_overruns += 1
            line = self._throttle(
                "realtime-lag",
                f"realtime: {plan.lag_s:.3f} s behind the wall clock; "
                "skipping ahead (the machine is too slow for real time)")
            if line:
                self._log.warn(line)
        self._stats.dropped_states += plan.dropped_states
        while self._step_count < plan.target_step:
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
        self._brakes.state_published(self._step_count, self._published_step)
        self._published_step = self._step_count
        self._answered = False
        sim = self.sim
        self._pacer.published(self._step_count, self._pacer.clock())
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
        if self._viewer is not None and not self._viewer.sync():
            self._viewer = None

    @contained
    def _publish_diagnostics(self) -> None:
        # the matched events keep this; refreshed here too in case an executor misses one
        self._clock_subscribers = self._clock_pub.get_subscription_count()
        inputs, sim = self._plant.inputs, self.sim
        level, message, values = self._diagnostics.report(SimSnapshot(
            self.config.clock_mode, self._sim_time_s(), sim.braked, self._brakes.reason, self._brakes.timed_out,
            self._brakes.command_age_s(self._step_count, self._dt_ns), self._paused, len(inputs), inputs.late,
            inputs.max_lateness_ns * 1e-9, sim.external_wrench_bodies, sim.external_joint_torques_nm.tolist()))
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        self._diag_pub.publish(serialize_diagnostic_array(sec, nanosec, [
            (level, "sim: MuJoCo plant", message, "mujoco", values)]))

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


def main(args=None) -> int:
    return run_node(SimNode, "sim", args)


if __name__ == "__main__":
    raise SystemExit(main())
