"""``controller``: the energy-aware impedance controller as a ROS 2 node, an adapter.

One control tick per ``joint_states`` message: the message is read as CDR bytes into
plain arrays (:mod:`..ros_wire.per_tick_messages`), stepped through
:class:`~energy_aware_controller.control.control_loop.ControlLoop`, and the torque goes
out on ``effort_commands`` first, before anything else in the tick. The policies live
in ROS-free modules of :mod:`..control.node_policies`: which joints a state carries
(``joint_state_input``), the tick time its stamp gives (``state_time``), a goal's
checks (``goal_input``), the per-state bookkeeping and the watchdog
(``controller_session``, ``state_watchdog``), what ``/diagnostics`` and ``~/constraints``
report (``controller_diagnostics``, ``controller_health``, ``constraint_values``). The
parameters' schema is :mod:`..config.node_parameters.controller` (declared by
:mod:`.controller_parameters`); a parameter set is validated in the on-set callback (by
building the new controller) and applied in the post-set callback. This node reads and
writes the messages, publishes, runs the timers and logs what the policies return
(throttled).

Topics, parameters and behaviour (inputs refused, the watchdog, ``~/energy``'s
layout): README.md, section "`controller`".
"""
from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from ..config.controller_config import controller_config_from_parameters
from ..control.node_policies.constraint_values import constraint_labels, constraint_values
from ..control.control_loop import ControlLoop
from ..control.controller import ENERGY_LABELS, EnergyAwareController
from ..control.node_policies.controller_diagnostics import controller_report
from ..control.node_policies.controller_session import ControllerSession
from ..errors import ConfigError, InputError
from ..control.node_policies.goal_input import checked_goal, submit_goal
from ..control.node_policies.joint_state_input import JointStateInput
from ..config.parameter_set import out_of_range, values_after
from ..control.node_policies.refused_input import RefusedInput
from ..model.so3 import matrix_to_quaternion_xyzw
from ..control.node_policies.state_time import StateTime
from ..control.node_policies.state_watchdog import watchdog_period_s
from ..description import resolve_urdf
from ..config.node_parameters.controller import NODE_PARAMETERS
from .controller_parameters import declare_controller_parameters
from .node_support import Throttle, contained, run_node
from .qos_profiles import CONTROLLER_OUTPUT_QOS, EFFORT_COMMAND_WRITER_QOS, GOAL_QOS, LATCHED_QOS
from ..ros_wire.per_tick_messages import (JointStateReader, LabelledStampedFloat64ArrayWriter, PoseStampedWriter,
                                          StampedFloat64ArrayWriter, serialize_diagnostic_array)
from .wall_markers import wall_markers


class ControllerNode(Node):
    """See the module docstring."""

    def __init__(self):
        super().__init__("controller")
        self._log = self.get_logger()
        self._throttle = Throttle()
        self._values, self._local = declare_controller_parameters(self)
        config = controller_config_from_parameters(self._values)
        controller = EnergyAwareController(config, urdf_path=resolve_urdf(config.robot_description_file))
        self._loop = ControlLoop(controller)
        self._session = ControllerSession(self._loop, self._local)  # control/node_policies/controller_session.py
        self._input = JointStateInput(controller.joint_names)  # control/node_policies/joint_state_input.py
        self._state_time = StateTime()  # control/node_policies/state_time.py
        self._base_frame = controller.config.base_frame
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        # per tick: serialized into preallocated buffers (ros_wire/per_tick_messages.py); the optional
        # topics only while someone subscribes (counts kept by the matched events)
        self._effort_pub = self.create_publisher(Float64MultiArray, "effort_commands", EFFORT_COMMAND_WRITER_QOS)
        self._energy_pub = self.create_publisher(Float64MultiArray, "~/energy", CONTROLLER_OUTPUT_QOS)
        self._subscribers = {"pose": 0, "constraints": 0}
        self._pose_pub = self.create_publisher(PoseStamped, "~/current_pose", CONTROLLER_OUTPUT_QOS,
                                               event_callbacks=self._count_subscribers("pose"))
        self._constraints_pub = self.create_publisher(Float64MultiArray, "~/constraints", CONTROLLER_OUTPUT_QOS,
                                                      event_callbacks=self._count_subscribers("constraints"))
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._hardware_id = self.get_fully_qualified_name()
        self._walls_pub = self.create_publisher(MarkerArray, "~/walls", LATCHED_QOS)
        self._state_reader = JointStateReader()
        self._effort_writer = StampedFloat64ArrayWriter(len(controller.joint_names))
        self._energy_writer = LabelledStampedFloat64ArrayWriter(len(ENERGY_LABELS), ",".join(ENERGY_LABELS))
        labels = constraint_labels(controller)
        self._constraints_writer = LabelledStampedFloat64ArrayWriter(len(labels), ",".join(labels))
        self._pose_writer = PoseStampedWriter(self._base_frame)

        # a set is validated (the new controller built) before it is accepted, and applied after
        self._validated_change = None  # (core values, node values, controller) of the set being made
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.create_subscription(JointState, "joint_states", self._on_joint_states, qos_profile_sensor_data,
                                 raw=True)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, GOAL_QOS)
        self._watchdog_timer = self.create_timer(watchdog_period_s(self._local["watchdog_timeout_s"]),
                                                 self._on_watchdog, clock=self._steady)
        self._diagnostics_due = False
        self.create_timer(self._local["diagnostics_period_s"], self._on_diagnostics_timer, clock=self._steady)
        self._publish_walls()
        self._log.info(f"controlling {list(controller.joint_names)} of {controller.robot.urdf_path.name}; "
                       f"E_max {controller.config.energy_limit_j} J, P_max {controller.config.power_limit_w} W, "
                       f"walls {[w.name for w in controller.walls if w.enabled]}, "
                       f"gravity compensation {'on' if controller.config.compensate_gravity else 'off'}; "
                       "waiting for joint_states")

    @property
    def controller(self) -> EnergyAwareController:
        return self._loop.controller

    def _count_subscribers(self, topic: str) -> PublisherEventCallbacks:
        def matched(info) -> None:
            self._subscribers[topic] = info.current_count
        return PublisherEventCallbacks(matched=matched)

    def _error(self, key: str, message: str) -> None:
        self._session.last_problem = message
        line = self._throttle(key, message)
        if line:
            self._log.error(line)

    def _refused(self, count: str, key: str, message: str) -> None:
        self._session.counts[count] += 1
        self._error(key, message)

    # -- joint_states: one tick each -----------------------------------------------------------
    @staticmethod
    def _state_fields(raw: bytes, reader: JointStateReader):
        """(sec, nanosec, names, position, velocity) of a serialized JointState."""
        fields = reader.read(raw)
        if fields is None:  # not little-endian CDR: rclpy reads it
            message = deserialize_message(raw, JointState)
            stamp = message.header.stamp
            fields = (stamp.sec, stamp.nanosec, tuple(message.name), np.asarray(message.position, dtype=float),
                      np.asarray(message.velocity, dtype=float))
        return fields

    @contained
    def _on_joint_states(self, raw: bytes) -> None:
        arrival = time.monotonic()
        session = self._session
        repeated = session.repeated_answer(raw)
        if repeated is not None:  # the same state again: the same answer again, without a tick
            self._effort_pub.publish(repeated)
            session.repeated(arrival)
            return
        try:
            sec, nanosec, names, position, velocity = self._state_fields(raw, self._state_reader)
        except ValueError as exc:
            self._refused("refused_states", "state-bytes", f"joint_states refused: {exc}")
            return
        try:
            q, dq = self._input.select(names, position, velocity)  # control/node_policies/joint_state_input.py
        except RefusedInput as exc:
            self._refused("refused_states", exc.key, str(exc))
            return
        answered = (sec, nanosec)  # the answer names the state's own stamp, even a zero one
        stamp_s, sec, nanosec = self._state_time.of(sec, nanosec, lambda: self.get_clock().now().nanoseconds)
        try:
            step = self._loop.step(q, dq, stamp_s)
        except InputError as exc:
            self._refused("refused_states", "state-input:" + str(exc).split(",")[0], f"joint_states refused: {exc}")
            return
        torque = step.torque_nm
        if not np.isfinite(torque).all():  # never publish a non-finite torque
            self._loop.deactivate()
            self._error("torque-nan", f"computed a non-finite torque {torque.tolist()} from q {q.tolist()}, "
                        f"dq {dq.tolist()}: not sent, controller re-activates on the next state")
            return
        command = self._effort_writer.serialize_stamped(torque, *answered)
        self._effort_pub.publish(command)  # first: the loop waits for it
        session.answered(raw, command)
        tick = step.tick
        self._energy_pub.publish(self._energy_writer.serialize(tick.energy, *answered))
        line = session.ticked(step, stamp_s, q, arrival, time.monotonic())
        if line:
            self._log.info(line)
        if self._subscribers["pose"] and self._local["publish_current_pose"]:
            pose = tick.ee_pose
            self._pose_pub.publish(self._pose_writer.serialize(sec, nanosec, pose.position_m,
                                                               matrix_to_quaternion_xyzw(pose.rotation)))
        if self._subscribers["constraints"] and self._local["publish_constraints"]:
            self._constraints_pub.publish(self._constraints_writer.serialize(
                constraint_values(self.controller, tick), *answered))
        session.tick_done(time.monotonic() - arrival)
        if self._diagnostics_due:  # in the slack after the command, not when the next state may come
            self._diagnostics_due = False
            self._on_diagnostics()

    # -- goal_pose ----------------------------------------------------------------------------
    @contained
    def _on_goal(self, message: PoseStamped) -> None:
        p, o = message.pose.position, message.pose.orientation
        try:
            goal, norm_warning = checked_goal(message.header.frame_id, self._base_frame, [p.x, p.y, p.z],
                                              [o.x, o.y, o.z, o.w])
        except RefusedInput as exc:
            self._refused("refused_goals", exc.key, str(exc))
            return
        if norm_warning:
            line = self._throttle("goal-norm", norm_warning)
            if line:
                self._log.warn(line)
        stamp = message.header.stamp
        try:
            received = submit_goal(self._loop, goal, stamp.sec, stamp.nanosec)
        except RefusedInput as exc:
            self._refused("refused_goals", exc.key, str(exc))
            return
        self._session.counts["goals"] += 1
        if received:
            self._log.info(received)

    # -- timers --------------------------------------------------------------------------------
    @contained
    def _on_watchdog(self) -> None:
        line = self._session.watchdog(time.monotonic())
        if line:
            self._error("watchdog", line)

    @contained
    def _on_diagnostics_timer(self) -> None:
        """While states flow, /diagnostics goes out right after the next tick (building it
        is slow on a cold cache: from the timer it would often hold up the state that
        arrives meanwhile); otherwise, or if no tick came since, from here."""
        flowing = self._session.states_flowing(time.monotonic(), self._local["diagnostics_period_s"])
        if flowing and not self._diagnostics_due:
            self._diagnostics_due = True
        else:
            self._diagnostics_due = False
            self._on_diagnostics()

    @contained
    def _on_diagnostics(self) -> None:
        # the matched events keep these; refreshed here too in case an executor misses one
        self._subscribers["pose"] = self._pose_pub.get_subscription_count()
        self._subscribers["constraints"] = self._constraints_pub.get_subscription_count()
        report = controller_report(self._session, self._subscribers["pose"], self._subscribers["constraints"])
        if report.period_warning:
            self._log.warning(report.period_warning)
        elif report.period_info:
            self._log.info(report.period_info)
        # serialized directly: building ~20 KeyValues and having rclpy convert them takes
        # a sizeable part of a period, long enough to make the state that arrived
        # meanwhile miss its period
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        self._diagnostics_pub.publish(serialize_diagnostic_array(sec, nanosec, [
            (report.level, "controller: energy-aware impedance", report.message, self._hardware_id, report.values)]))

    # -- parameters ----------------------------------------------------------------------------
    def _validate_parameters(self, parameters) -> SetParametersResult:
        """On-set callback: accept a set only if the controller it gives can be built (a
        bad value is refused naming it, the old one kept); the controller built is applied
        by :meth:`_apply_parameters` once rclpy has set the values."""
        self._validated_change = None
        candidate, local = values_after(self._values, self._local, ((p.name, p.value) for p in parameters))
        reason = out_of_range(local, NODE_PARAMETERS)  # config/parameter_set.py
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        try:
            controller = EnergyAwareController(controller_config_from_parameters(candidate),
                                               robot=self.controller.robot)
        except (ConfigError, ValueError) as exc:
            reason = f"refused, keeping the old value: {exc}"
            self._log.error(f"parameter change {[p.name for p in parameters]} {reason}")
            return SetParametersResult(successful=False, reason=reason)
        self._validated_change = (candidate, local, controller)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        """Post-set callback: the validated controller replaces the running one, the
        watchdog follows its timeout, the walls are republished when they changed."""
        change, self._validated_change = self._validated_change, None
        if change is None:
            return
        self._values, self._local, controller = change
        self._session.settings = self._local
        self._loop.replace_controller(controller)
        period_ns = int(watchdog_period_s(self._local["watchdog_timeout_s"]) * 1e9)
        if period_ns != self._watchdog_timer.timer_period_ns:
            self._watchdog_timer.timer_period_ns = period_ns
        self._log.info("parameters changed: " + ", ".join(
            f"{p.name} = {p.value.tolist() if hasattr(p.value, 'tolist') else p.value!r}" for p in parameters))
        if any(p.name.startswith("walls.") for p in parameters):
            self._publish_walls()

    def _publish_walls(self) -> None:
        self._walls_pub.publish(wall_markers(self.controller.walls, self._base_frame, self.get_clock().now().to_msg()))


def main(args=None) -> int:
    return run_node(ControllerNode, "controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
