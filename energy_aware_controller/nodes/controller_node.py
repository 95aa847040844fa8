"""``controller``: the energy-aware impedance controller as a ROS 2 node, an adapter.

One control tick per ``joint_states`` message: the message is read as CDR bytes into
plain arrays (:mod:`..ros_wire.per_tick_messages`), stepped through
:class:`~energy_aware_controller.core.control_loop.ControlLoop`, and the torque goes
out on ``effort_commands`` first, before anything else in the tick. The policies live
in ROS-free modules: the diagnostics' OK / WARN / ERROR decision in
:mod:`..core.controller_health`, the watchdog's rules in :mod:`..core.state_watchdog`,
the parameters' schema in :mod:`..node_parameters.controller` (declared by
:mod:`.controller_parameters`). A parameter set is validated in the on-set callback
(by building the new controller) and applied in the post-set callback.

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
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from ..core.config import controller_config_from_parameters
from ..core.control_loop import ControlLoop
from ..core.controller import ENERGY_LABELS, EnergyAwareController
from ..core.controller_health import StatePeriodMonitor, health, late_states_warning, tick_warnings
from ..core.errors import ConfigError, InputError
from ..core.so3 import matrix_to_quaternion_xyzw
from ..core.state_watchdog import goal_kept_after_stall, watchdog_period_s
from ..description import resolve_urdf
from ..node_parameters.controller import NODE_PARAMETERS
from .controller_parameters import declare_controller_parameters
from .node_support import Throttle, contained, run_node
from .ros_conversions import pose_from_message
from ..ros_wire.per_tick_messages import (JointStateReader, LabelledStampedFloat64ArrayWriter, PoseStampedWriter,
                                         StampedFloat64ArrayWriter, serialize_diagnostic_array)
from .wall_markers import wall_markers

# effort_commands: reliable, so reliable subscribers (ros2_control's forward effort controller,
# ``ros2 topic echo``) and best-effort ones (the sim) all connect; keep last 1: only the
# newest torque is worth sending again
EFFORT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)
# ~/energy, ~/current_pose, ~/constraints: keep last 2000, so a reliable subscriber that falls
# behind (a recorder on a busy machine, up to ~1 s at a lockstep rate of 2 kHz) can still be
# repaired; with 10 it lost every tick older than the last 10
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


MAX_PENDING_GOALS = 10000  # goals stamped ahead of the state clock, waiting for their time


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
        self._joint_names = controller.joint_names
        self._base_frame = controller.config.base_frame
        self._index_cache: tuple[tuple[str, ...], np.ndarray] | None = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        self._last_state_arrival: float | None = None
        # the last state before a watchdog stop and the goal then (a short stall of a braked arm keeps it)
        self._last_state: tuple[float, np.ndarray] | None = None
        self._stalled: tuple[float, np.ndarray, object] | None = None
        self._stale = True
        self._last_step = None
        self._last_problem = "no joint_states received yet"
        self._counts = {"ticks": 0, "refused_states": 0, "refused_goals": 0, "goals": 0, "watchdog_stops": 0,
                        "repeated_states": 0, "goals_kept_after_stall": 0}
        self._tick_times_s: list[float] = []
        # state-stamp steps between the last ticks: a source that sends at another period than
        # loop_period_s is reported (the control loop's caps follow a longer one, loop_period.py)
        self._state_periods = StatePeriodMonitor()
        self._max_state_gap_s = 0.0  # largest wall-time gap between states this diagnostics period

        # per tick: serialized into preallocated buffers (ros_wire/per_tick_messages.py); the optional
        # topics only while someone subscribes (counts kept by the matched events)
        self._effort_pub = self.create_publisher(Float64MultiArray, "effort_commands", EFFORT_QOS)
        self._energy_pub = self.create_publisher(Float64MultiArray, "~/energy", OUTPUT_QOS)
        self._subscribers = {"pose": 0, "constraints": 0}
        self._pose_pub = self.create_publisher(PoseStamped, "~/current_pose", OUTPUT_QOS,
                                               event_callbacks=self._count_subscribers("pose"))
        self._constraints_pub = self.create_publisher(Float64MultiArray, "~/constraints", OUTPUT_QOS,
                                                      event_callbacks=self._count_subscribers("constraints"))
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._hardware_id = self.get_fully_qualified_name()
        self._walls_pub = self.create_publisher(MarkerArray, "~/walls", LATCHED_QOS)
        self._state_reader = JointStateReader()
        self._effort_writer = StampedFloat64ArrayWriter(len(self._joint_names))
        self._last_state_raw: bytes | None = None  # the state last answered, and the answer
        self._last_command: bytes | None = None
        self._energy_writer = LabelledStampedFloat64ArrayWriter(len(ENERGY_LABELS), ",".join(ENERGY_LABELS))
        labels = self._constraint_labels(controller)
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
        self._log.info(f"controlling {list(self._joint_names)} of {controller.robot.urdf_path.name}; "
                       f"E_max {controller.config.energy_limit_j} J, P_max {controller.config.power_limit_w} W, "
                       f"walls {[w.name for w in controller.walls if w.enabled]}, "
                       f"gravity compensation {'on' if controller.config.compensate_gravity else 'off'}; "
                       "waiting for joint_states")

    # -- helpers ---------------------------------------------------------------------------
    @property
    def controller(self) -> EnergyAwareController:
        return self._loop.controller

    @staticmethod
    def _constraint_labels(controller: EnergyAwareController) -> tuple[str, ...]:
        points = [p.name for p in controller.points]
        return (tuple(f"distance:{p}" for p in points) + tuple(f"sigma:{p}" for p in points)
                + tuple(f"tau_jla:{j}" for j in controller.joint_names)
                + tuple(f"tau_cc:{j}" for j in controller.joint_names))

    def _count_subscribers(self, topic: str) -> PublisherEventCallbacks:
        def matched(info) -> None:
            self._subscribers[topic] = info.current_count
        return PublisherEventCallbacks(matched=matched)

    def _error(self, key: str, message: str) -> None:
        self._last_problem = message
        line = self._throttle(key, message)
        if line:
            self._log.error(line)

    def _joint_index(self, names: tuple[str, ...]) -> np.ndarray | None:
        """Indices of our joints in a JointState's name list (cached per name order)."""
        cache = self._index_cache
        if cache is not None and (cache[0] is names or cache[0] == names):
            return cache[1]
        key = names
        if len(set(key)) != len(key):
            duplicates = sorted({n for n in key if key.count(n) > 1})
            self._error("state-duplicates", f"joint_states refused: duplicate joint names {duplicates}")
            return None
        missing = [n for n in self._joint_names if n not in key]
        if missing:
            self._error("state-missing", f"joint_states refused: missing joints {missing} (got {list(key)})")
            return None
        index = np.array([key.index(n) for n in self._joint_names])
        self._index_cache = (key, index)
        return index

    # -- callbacks ---------------------------------------------------------------------------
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
        if raw == self._last_state_raw and self._last_command is not None and not self._stale:
            # the same state again (a lockstep sim repeats a state it got no answer to):
            # the same answer again, without a tick
            self._effort_pub.publish(self._last_command)
            self._last_state_arrival = arrival
            self._counts["repeated_states"] += 1
            return
        try:
            sec, nanosec, names, position, velocity = self._state_fields(raw, self._state_reader)
        except ValueError as exc:
            self._counts["refused_states"] += 1
            self._error("state-bytes", f"joint_states refused: {exc}")
            return
        index = self._joint_index(names)
        if index is None:
            self._counts["refused_states"] += 1
            return
        n_names = len(names)
        if len(position) != n_names or len(velocity) != n_names:
            self._counts["refused_states"] += 1
            self._error("state-lengths", f"joint_states refused: {n_names} names but {len(position)} "
                        f"positions and {len(velocity)} velocities (velocities are required)")
            return
        q = position[index]
        dq = velocity[index]
        answered = (sec, nanosec)  # the answer names the state's own stamp, even a zero one
        if sec or nanosec:
            stamp_s = sec + nanosec * 1e-9
        else:  # no stamp: the node clock's time
            now_ns = self.get_clock().now().nanoseconds
            sec, nanosec = divmod(now_ns, 1_000_000_000)
            stamp_s = now_ns * 1e-9
        was_stale = self._stale
        try:
            step = self._loop.step(q, dq, stamp_s)
        except InputError as exc:
            self._counts["refused_states"] += 1
            self._error("state-input:" + str(exc).split(",")[0], f"joint_states refused: {exc}")
            return
        torque = step.torque_nm
        if not np.isfinite(torque).all():  # never publish a non-finite torque
            self._loop.deactivate()
            self._error("torque-nan", f"computed a non-finite torque {torque.tolist()} from q {q.tolist()}, "
                        f"dq {dq.tolist()}: not sent, controller re-activates on the next state")
            return
        command = self._effort_writer.serialize_stamped(torque, *answered)
        self._effort_pub.publish(command)  # first: the loop waits for it
        self._last_state_raw, self._last_command = raw, command
        tick = step.tick
        self._energy_pub.publish(self._energy_writer.serialize(tick.energy, *answered))
        stalled, self._stalled = self._stalled, None
        if self._last_state is not None and not step.activated:
            self._state_periods.add(stamp_s - self._last_state[0])
        self._last_state = (stamp_s, q)
        if self._last_state_arrival is not None and not was_stale:
            self._max_state_gap_s = max(self._max_state_gap_s, arrival - self._last_state_arrival)
        # the watchdog counts from the end of this tick: a slow tick (a cold first one on a
        # loaded machine) is no gap in the states
        self._last_state_arrival = time.monotonic()
        self._stale = False
        if step.activated and stalled is not None and self._keep_goal_after_stall(stalled, stamp_s, q):
            pass
        elif step.activated:
            verb = "resuming" if was_stale and self._counts["ticks"] else "active"
            self._log.info(f"{verb}: holding {'the goal' if self._loop.has_user_goal else 'the current pose'} "
                           f"{np.round(self._loop.goal.position_m, 4).tolist()} m, stiffness ramping in over "
                           f"{self.controller.config.stiffness_ramp_s} s")
        elif was_stale:
            self._log.info("resuming: the state clock continued across the gap (the source stalled, no robot "
                           "time was lost), keeping the goal")
        if self._subscribers["pose"] and self._local["publish_current_pose"]:
            pose = tick.ee_pose
            self._pose_pub.publish(self._pose_writer.serialize(sec, nanosec, pose.position_m,
                                                               matrix_to_quaternion_xyzw(pose.rotation)))
        if self._subscribers["constraints"] and self._local["publish_constraints"]:
            self._publish_constraints(tick, answered)
        self._last_step = step
        self._counts["ticks"] += 1
        self._tick_times_s.append(time.monotonic() - arrival)
        if self._diagnostics_due:  # in the slack after the command, not when the next state may come
            self._diagnostics_due = False
            self._on_diagnostics()

    def _keep_goal_after_stall(self, stalled, stamp_s: float, q: np.ndarray) -> bool:
        """After a stall shorter than goal_hold_timeout_s of state time across which no joint
        moved more than goal_hold_tolerance_rad (the robot or sim held the arm with its
        brakes), give the re-activated loop its goal back (the stiffness ramps in again)."""
        stopped_s, stopped_q, goal = stalled
        gap_s = stamp_s - stopped_s
        moved_rad = float(np.max(np.abs(q - stopped_q)))
        if goal is None or not goal_kept_after_stall(gap_s, moved_rad, self._local["goal_hold_timeout_s"],
                                                     self._local["goal_hold_tolerance_rad"]):
            return False
        self._loop.set_goal(goal)
        self._counts["goals_kept_after_stall"] += 1
        self._log.info(f"resuming after a stall of {1000 * gap_s:.0f} ms of state time: the arm moved "
                       f"{moved_rad:.4f} rad at most, keeping the goal "
                       f"{np.round(goal.position_m, 4).tolist()} m, stiffness ramping in over "
                       f"{self.controller.config.stiffness_ramp_s} s")
        return True

    @contained
    def _on_diagnostics_timer(self) -> None:
        """While states flow, /diagnostics goes out right after the next tick (building it
        takes a few hundred us on a cold cache: from the timer it would often hold up the
        state that arrives meanwhile); otherwise, or if no tick came since, from here."""
        flowing = (not self._stale and self._last_state_arrival is not None
                   and time.monotonic() - self._last_state_arrival < self._local["diagnostics_period_s"])
        if flowing and not self._diagnostics_due:
            self._diagnostics_due = True
        else:
            self._diagnostics_due = False
            self._on_diagnostics()

    def _publish_constraints(self, tick, stamp: tuple[int, int]) -> None:
        controller = self.controller
        sigma = np.zeros(len(controller.points))
        if tick.wall_contacts:
            names = [p.name for p in controller.points]
            for contact in tick.wall_contacts:
                sigma[names.index(contact.point)] += contact.sigma
        self._constraints_pub.publish(self._constraints_writer.serialize(np.concatenate(
            (tick.point_distances_m, sigma, tick.joint_limit_torque_nm, tick.wall_torque_nm)), *stamp))

    @contained
    def _on_goal(self, message: PoseStamped) -> None:
        frame = message.header.frame_id.lstrip("/")
        if frame not in ("", self._base_frame):
            self._counts["refused_goals"] += 1
            self._error("goal-frame", f"goal_pose refused: frame_id {message.header.frame_id!r} is not the base "
                        f"frame {self._base_frame!r} (no tf lookup here: transform it before publishing)")
            return
        try:
            goal = pose_from_message(message.pose)
        except InputError as exc:
            self._counts["refused_goals"] += 1
            self._error("goal-input:" + str(exc).split(",")[0], f"goal_pose refused: {exc}")
            return
        o = message.pose.orientation
        norm = float(np.sqrt(o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w))
        if abs(norm - 1.0) > 1e-3:
            line = self._throttle("goal-norm", f"goal_pose quaternion has norm {norm:.6g}: normalised")
            if line:
                self._log.warn(line)
        first = not self._loop.has_user_goal and not self._loop.pending_goals
        stamp = message.header.stamp
        if stamp.sec or stamp.nanosec:
            if self._loop.pending_goals >= MAX_PENDING_GOALS:
                self._counts["refused_goals"] += 1
                self._error("goal-queue", f"goal_pose refused: {MAX_PENDING_GOALS} goals already wait for their "
                            "stamps (a publisher stamping goals far in the future?)")
                return
            self._loop.schedule_goal(goal, stamp.sec + stamp.nanosec * 1e-9)
        else:
            self._loop.set_goal(goal)
        self._counts["goals"] += 1
        if first:
            self._log.info(f"goal received: {np.round(goal.position_m, 4).tolist()} m")

    @contained
    def _on_watchdog(self) -> None:
        if self._stale or self._last_state_arrival is None:
            return
        age_s = time.monotonic() - self._last_state_arrival
        if age_s > self._local["watchdog_timeout_s"]:
            self._stale = True
            if self._last_state is not None:
                self._stalled = (*self._last_state, self._loop.goal if self._loop.has_user_goal else None)
            self._loop.suspend(resume_within_s=self._local["watchdog_timeout_s"])
            self._counts["watchdog_stops"] += 1
            self._error("watchdog", f"joint_states stopped {1000 * age_s:.0f} ms ago (watchdog "
                        f"{1000 * self._local['watchdog_timeout_s']:.0f} ms): stopped commanding")

    @contained
    def _on_diagnostics(self) -> None:
        # the matched events keep these; refreshed here too in case an executor misses one
        self._subscribers["pose"] = self._pose_pub.get_subscription_count()
        self._subscribers["constraints"] = self._constraints_pub.get_subscription_count()
        step = self._last_step
        values = {k: str(v) for k, v in self._counts.items()}
        times = np.asarray(self._tick_times_s)
        self._tick_times_s = []
        gap_s, self._max_state_gap_s = self._max_state_gap_s, 0.0
        values["max_state_gap_ms"] = f"{1000 * gap_s:.1f}"
        # what this node's writers have matched: ~/current_pose and ~/constraints are computed
        # and published only while these are > 0 (a reader the graph shows may not be matched yet)
        values["current_pose_subscribers"] = str(self._subscribers["pose"])
        values["constraints_subscribers"] = str(self._subscribers["constraints"])
        if times.size:
            values["tick_time_median_us"] = f"{1e6 * np.median(times):.0f}"
            values["tick_time_max_us"] = f"{1e6 * times.max():.0f}"
        warnings = []
        median_period_s, period_warning = self._period_check()
        if median_period_s is not None:
            values["state_period_median_ms"] = f"{1000 * median_period_s:.4g}"
        values["assumed_loop_period_ms"] = f"{1000 * self.controller.assumed_loop_period_s:.4g}"
        if period_warning:
            warnings.append(period_warning)
        late = late_states_warning(gap_s, self._local["watchdog_timeout_s"])
        if late:
            warnings.append(late)
        if step is not None:
            tick = step.tick
            values.update({label: f"{value:.6g}" for label, value in zip(ENERGY_LABELS, tick.energy)})
            values["stored_energy_j"] = f"{tick.stored_energy_j:.6g}"
            values["goal"] = "user" if self._loop.has_user_goal else "holding pose"
            values["pending_goals"] = str(self._loop.pending_goals)
            values["spring_stability_scale"] = f"{tick.spring_stability_scale:.4g}"
            warnings += tick_warnings(step)
        level, message = health(self._stale, self._last_problem, warnings)  # core/controller_health.py
        # serialized directly: building ~20 KeyValues and having rclpy convert them took
        # ~0.5 ms, long enough to make the state that arrived meanwhile miss its period
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        self._diagnostics_pub.publish(serialize_diagnostic_array(
            sec, nanosec, [(level, "controller: energy-aware impedance", message, self._hardware_id, values)]))

    def _period_check(self) -> tuple[float | None, str]:
        """(median state period or None, warning or ""): the state period against
        ``loop_period_s`` (core/controller_health.py); a mismatch is logged once when it
        starts and once when it ends."""
        verdict = self._state_periods.verdict(self.controller.config.loop_period_s,
                                              self.controller.assumed_loop_period_s)
        if verdict.started:
            self._log.warning(verdict.warning)
        elif verdict.ended:
            self._log.info(f"joint_states period {1000 * verdict.median_s:.3g} ms matches loop_period_s again")
        return verdict.median_s, verdict.warning

    def _validate_parameters(self, parameters) -> SetParametersResult:
        """On-set callback: accept a set only if the controller it gives can be built (a
        bad value is refused naming it, the old one kept); the controller built is applied
        by :meth:`_apply_parameters` once rclpy has set the values."""
        self._validated_change = None
        candidate = dict(self._values)
        local = dict(self._local)
        for parameter in parameters:
            if parameter.name in candidate:
                value = parameter.value
                candidate[parameter.name] = list(value) if isinstance(value, (list, tuple)) else value
            elif parameter.name in local:
                local[parameter.name] = parameter.value
        spec_by_name = {s.name: s for s in NODE_PARAMETERS}
        for name, value in local.items():
            spec = spec_by_name[name]
            if spec.type == "double" and not (spec.minimum <= value <= spec.maximum):
                return SetParametersResult(successful=False, reason=f"{name} = {value} outside "
                                           f"[{spec.minimum}, {spec.maximum}]")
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
