"""``sim``: the MuJoCo plant of the arm as a ROS 2 node (headless, optional viewer), an adapter.

The node turns messages into plain values and back; the plant and its policies are
ROS-free: the commands it takes, its steps, brakes and lockstep wait and what a state
carries :class:`..sim.plant_session.PlantSession` (on :class:`..sim.plant_stepper.PlantStepper`,
the plant's side of a step the in-process closed loop steps too); the pushes
:mod:`..sim.external_inputs`; the diagnostics' levels :mod:`..sim.sim_diagnostics`; the
parameters :mod:`..config.node_parameters.sim` (validated by :mod:`.sim_parameters`). What the
session reports becomes log lines and diagnostics counts in :mod:`.sim_event_log`.

Topics, parameters, the clock modes (``realtime``, ``lockstep``) and the brakes:
README.md, section "`sim`".
"""
from __future__ import annotations

import json
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..errors import InputError
from ..description import resolve_urdf
from ..sim.external_inputs import ExternalInputs
from ..sim.plant_session import PUBLISH, PUBLISH_AGAIN, PlantSession, Refusal
from ..sim.sim_diagnostics import SimDiagnostics
from ..sim.simulation import Simulation
from ..sim.viewer import SimViewer
from .node_support import Throttle, contained, run_node
from .qos_profiles import CLOCK_QOS, EFFORT_COMMAND_READER_QOS, PUSH_QOS, SIM_STATE_QOS
from .sim_event_log import SimEventLog
from ..ros_wire.per_tick_messages import (ClockWriter, JointStateWriter, read_float64_array_with_label,
                                          serialize_diagnostic_array, stamp_from_label)
from .sim_parameters import SimNodeConfig, read_sim_parameters

_NEVER_DONE = Future()

class SimNode(Node):
    """The simulated arm over ROS (see module docstring)."""

    _step_count = property(lambda self: self._plant.step_count)
    _stats = property(lambda self: self._diagnostics.stats, doc="the counts of this diagnostics period")

    def __init__(self):
        super().__init__("sim")
        self.config: SimNodeConfig
        self.config, paused = read_sim_parameters(self)  # paused: the one runtime parameter
        config = self.config
        urdf = resolve_urdf(config.robot_description_file)
        self.sim = Simulation.from_urdf(urdf, config.plant_options, config.joint_names)
        self.sim.reset(config.initial_positions_rad)
        self.sim.engage_brake()
        self._log = self.get_logger()
        self._throttle = Throttle()
        self._diagnostics = SimDiagnostics()
        self._events = SimEventLog(self._log, self._throttle, self._diagnostics, config.lockstep_timeout_s)
        self._lockstep = config.clock_mode == "lockstep"
        self._session = PlantSession(
            self.sim, lockstep=self._lockstep, timestep_s=config.timestep_s,
            steps_per_publish=config.publish_every_n_steps, command_delay_steps=config.command_delay_steps,
            command_timeout_s=config.command_timeout_s, lockstep_timeout_s=config.lockstep_timeout_s,
            clock_period_s=config.clock_period_s, encoder_resolution_rad=config.encoder_resolution_rad,
            paused=paused, events=self._events)
        self._plant = self._session.plant
        self._pacer = self._session.pacer
        self._inputs = ExternalInputs(self._plant)
        self._steps_per_publish = config.publish_every_n_steps
        self._latency = {"states": [], "commands": []} if config.latency_log_file else None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # per step: serialized into preallocated buffers (ros_wire/per_tick_messages.py)
        self._state_writer = JointStateWriter(self.sim.joint_names)
        self._clock_writer = ClockWriter()
        self._clock_subscribers = 0  # kept by the matched events: /clock only while someone listens
        self._state_pub = self.create_publisher(JointState, "joint_states", SIM_STATE_QOS)
        self._clock_pub = self.create_publisher(Clock, config.clock_topic, CLOCK_QOS,
                                                event_callbacks=PublisherEventCallbacks(matched=self._on_clock_matched))
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Float64MultiArray, "effort_commands", self._on_command, EFFORT_COMMAND_READER_QOS,
                                 raw=True)
        self.create_subscription(WrenchStamped, "external_wrench", self._on_wrench, PUSH_QOS)
        self.create_subscription(Float64MultiArray, "external_joint_torques", self._on_joint_torques, PUSH_QOS)
        # wall-time timers on the steady clock, the one the real-time pacing counts with
        # (a system clock that is stepped or slewed would shift them against it)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._diagnostics_due = False
        self._last_command_wall: float | None = None
        self.create_timer(config.diagnostics_period_s, self._on_diagnostics_timer, clock=steady)

        self._viewer = (SimViewer.open(self.sim.model, self.sim.data, self._log.info, self._log.warn, self._log.error)
                        if config.viewer else None)
        self._last_state_bytes = b""
        if self._lockstep:
            self.create_timer(max(config.lockstep_timeout_s / 4.0, 0.001), self._check_lockstep_timeout,
                              clock=steady)
        self._publish_state()
        self._stopping = False
        self._log.info(
            f"simulating {urdf.name} ({self.sim.n_joints} joints {list(self.sim.joint_names)}), "
            f"{config.clock_mode}, dt={config.timestep_s} s, publishing every "
            f"{self._steps_per_publish} step(s), /clock every {self._session.clock_steps} step(s); "
            "brakes on until the first effort command")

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
            return self._events.command_not_taken(Refusal("command-bytes", "malformed message", str(exc)))
        outcome = self._session.take_command(command, answers_ns)
        if outcome is not None:
            return self._events.command_not_taken(outcome)
        if self._latency is not None:
            self._latency["commands"].append(received)
        self._last_command_wall = time.monotonic()
        if self._session.step_on_command() is PUBLISH:
            self._publish_state()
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
            refused = self._session.set_paused(parameter.value)
            if refused:
                return SetParametersResult(successful=False, reason=refused)
            self._log.info("paused: sim time held" if parameter.value else "running")
        return SetParametersResult(successful=True)

    @contained
    def _on_wrench(self, msg: WrenchStamped) -> None:
        body = msg.header.frame_id
        force = (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z)
        torque = (msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z)
        try:
            self._inputs.push_wrench(body, force, torque, msg.header.stamp.sec * 1_000_000_000
                                     + msg.header.stamp.nanosec)
        except InputError as exc:
            return self._events.wrench_refused(exc)
        self._events.wrench_taken(body, force, torque)

    @contained
    def _on_joint_torques(self, msg: Float64MultiArray) -> None:
        try:
            values = self._inputs.checked_joint_torques(msg.data)
            stamp_ns = 0
            if msg.layout.dim:
                try:
                    stamp_ns = stamp_from_label(msg.layout.dim[0].label) or 0
                except ValueError as exc:
                    raise InputError(str(exc)) from None
            self._inputs.push_joint_torques(values, stamp_ns)
        except InputError as exc:
            return self._events.joint_torques_refused(exc)
        self._events.joint_torques_taken(msg.data)

    # ------------------------------------------------------------------ stepping
    @contained
    def _check_lockstep_timeout(self) -> None:
        action = self._session.lockstep_check()
        if action is PUBLISH:
            self._publish_state()
        elif action is PUBLISH_AGAIN:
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

    @contained
    def _realtime_tick(self) -> None:
        if self._session.realtime_deadline() is PUBLISH:
            self._publish_state()

    # ------------------------------------------------------------------ outputs
    def _publish_state(self, again: bool = False) -> None:
        """The state of the current step; ``again``: the same state once more (lockstep,
        no answer yet), the same bytes, and /clock with it for nodes that joined since."""
        sec, nanosec = divmod(self._plant.time_ns, 1_000_000_000)
        if again:
            self._state_pub.publish(self._last_state_bytes)
            if self._clock_subscribers:
                self._clock_pub.publish(self._clock_writer.serialize(sec, nanosec))
            self._session.state_sent()
            return
        position, velocity, with_clock = self._session.state_out(self._clock_subscribers > 0)
        self._last_state_bytes = self._state_writer.serialize(sec, nanosec, position, velocity,
                                                              self.sim.applied_torque_nm)
        self._state_pub.publish(self._last_state_bytes)
        if self._latency is not None:
            self._latency["states"].append(time.perf_counter())
        # after the state (the controller answers the state, not the clock), and only
        # while someone listens
        if with_clock:
            self._clock_pub.publish(self._clock_writer.serialize(sec, nanosec))
        self._session.state_sent()
        if self._viewer is not None and not self._viewer.sync():
            self._viewer = None

    @contained
    def _publish_diagnostics(self) -> None:
        # the matched events keep this; refreshed here too in case an executor misses one
        self._clock_subscribers = self._clock_pub.get_subscription_count()
        level, message, values = self._diagnostics.report(self._session.snapshot())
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


def main(args=None) -> int:
    return run_node(SimNode, "sim", args)


if __name__ == "__main__":
    raise SystemExit(main())
