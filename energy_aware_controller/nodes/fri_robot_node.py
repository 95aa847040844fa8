"""``fri_robot``: a KUKA controller on the FRI wire, backed by MuJoCo (for tests and demos).

A thin ROS wrapper around :class:`energy_aware_controller.fri.robot_emulator.FriRobotEmulator`
(see there for the session state machine, the command modes' laws, e.g. TORQUE's
``τ = g(q) + K (q_cmd − q) − D q̇ + τ_FRI``, safety stops and impairments). The
emulator runs in a process of its own
(:mod:`energy_aware_controller.fri.robot_emulator_process`: SCHED_FIFO
``realtime_priority`` when allowed, send slots on the monotonic clock), so that
its send period does not depend on this node's interpreter; this node only
forwards commands and reports.

Ports: the emulator sends from ``bind_host:bind_port`` (default 127.0.0.1:30201, a
fixed port, so that a client filtering on the robot's address and port can be
tested) to ``client_host:client_port`` (default 127.0.0.1:30200, KUKA's client
port). On one host run the bridge with ``remote_host:=127.0.0.1
remote_port:=30201``.

Topics:

* publishes ``/diagnostics`` every ``diagnostics_period_s``: session state,
  quality, safety state, stop reason, counters (timely / late / missed replies,
  drops, duplicates, header errors, safety stops, overlay aborts), client round
  trip p50/p99 (µs), the send loop's pacing (share of slots sent on time,
  lateness and gaps p99/max, µs).
* subscribes ``~/external_torque`` (std_msgs/Float64MultiArray, 7 values, N m):
  joint torques applied to the simulated arm by "the environment" until replaced.

Services:

* ``~/reset_safety_stop`` (std_srvs/Trigger): acknowledge a safety stop; the session
  reopens.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .node_support import Throttle, declare_read_only_parameters, run_node
from ..core.errors import ConfigError, InputError
from ..core.iiwa7 import IIWA7_FRI_EMULATOR_START_POSE_RAD
from ..fri.robot_emulator import (DEFAULT_ROBOT_PORT, EMULATED_COMMAND_MODES,
                                  EmulatorConfig)
from ..fri.robot_emulator_process import FriRobotEmulatorProcess
from .fri_bridge_node import declare_fri_version

PARAMETERS = {
    "send_period_ms": (1, "FRI send period: one monitoring message every this many ms", (1, 10)),
    "receive_multiplier": (1, "the client answers every N-th message (0 or 1 = every one)", (0, 100)),
    "client_host": ("127.0.0.1", "address of the FRI client (the bridge)", None),
    "client_port": (30200, "UDP port of the FRI client", (1, 65535)),
    "bind_host": ("127.0.0.1", "local address of the robot's UDP socket", None),
    "bind_port": (DEFAULT_ROBOT_PORT, "local UDP port the robot sends from (0 = any free port)", (0, 65535)),
    "client_command_mode": ("TORQUE", f"ClientCommandMode of the emulated application, one of "
                            f"{list(EMULATED_COMMAND_MODES)} (others are refused)", None),
    "stiffness_nm_per_rad": ([0.0] * 7, "joint impedance stiffness K per joint (N m/rad); 0 = pure torque", None),
    "damping_nms_per_rad": ([0.0] * 7, "joint impedance damping D per joint (N m s/rad)", None),
    "initial_positions_rad": (list(IIWA7_FRI_EMULATOR_START_POSE_RAD), "start configuration A1..A7 (rad)", None),
    "auto_start_commanding": (True, "start the overlay (COMMANDING_WAIT) once MONITORING_READY", None),
    "commanding_delay_s": (0.1, "time in MONITORING_READY before the overlay starts (s)", (0.0, 60.0)),
    "commanding_wait_cycles": (10, "valid commands in COMMANDING_WAIT before COMMANDING_ACTIVE", (1, 10000)),
    "quality_window": (200, "messages over which the share of timely replies sets the quality", (10, 100000)),
    "reply_deadline_cycles": (1, "a reply is timely if it arrives within this many send periods "
                              "(1 = before the next message, as the real robot)", (1, 1000)),
    "velocity_limit_factor": (2.0, "safety stop when commanded positions move faster than this times "
                              "the joint velocity limit", (0.1, 100.0)),
    "loss_probability": (0.0, "probability of dropping each datagram, both directions", (0.0, 1.0)),
    "duplicate_probability": (0.0, "probability of sending a monitoring message twice", (0.0, 1.0)),
    "delay_s": (0.0, "extra latency of every received command (s)", (0.0, 1.0)),
    "seed": (0, "random seed of the impairments", (0, 2**31 - 1)),
    "robot_description_file": ("", "URDF of the simulated arm; '' = the packaged iiwa 7", None),
    "diagnostics_period_s": (0.5, "period of /diagnostics (s)", (0.05, 5.0)),
    "realtime_priority": (40, "SCHED_FIFO priority of the emulator process (1-98); 0 = normal scheduling. "
                          "Without the permission it runs normally and warns", (0, 98)),
}


class FriRobotNode(Node):
    exit_code = 0  # 1 once the emulator process died under the node; main() returns it

    def __init__(self):
        super().__init__("fri_robot")
        fri_version = declare_fri_version(self, "FRI wire schema spoken")
        values = declare_read_only_parameters(self, PARAMETERS)
        self._log = self.get_logger()
        self._throttle = Throttle()
        try:
            config = EmulatorConfig(
                fri_version=fri_version,
                send_period_ms=int(values["send_period_ms"]),
                receive_multiplier=int(values["receive_multiplier"]),
                client_host=str(values["client_host"]),
                client_port=int(values["client_port"]),
                bind_host=str(values["bind_host"]),
                bind_port=int(values["bind_port"]),
                client_command_mode=str(values["client_command_mode"]),
                stiffness_nm_per_rad=tuple(float(v) for v in values["stiffness_nm_per_rad"]),
                damping_nms_per_rad=tuple(float(v) for v in values["damping_nms_per_rad"]),
                initial_position_rad=tuple(float(v) for v in values["initial_positions_rad"]),
                auto_start_commanding=bool(values["auto_start_commanding"]),
                commanding_delay_s=float(values["commanding_delay_s"]),
                commanding_wait_cycles=int(values["commanding_wait_cycles"]),
                quality_window=int(values["quality_window"]),
                reply_deadline_cycles=int(values["reply_deadline_cycles"]),
                velocity_limit_factor=float(values["velocity_limit_factor"]),
                loss_probability=float(values["loss_probability"]),
                duplicate_probability=float(values["duplicate_probability"]),
                delay_s=float(values["delay_s"]),
                seed=int(values["seed"]),
                urdf_path=str(values["robot_description_file"]),
            )
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"invalid parameters: {exc}") from exc
        self.emulator = FriRobotEmulatorProcess(config, realtime_priority=int(values["realtime_priority"]),
                                                report_period_s=min(0.2, float(values["diagnostics_period_s"])),
                                                on_event=self._on_event, on_exit=self._on_emulator_exit)
        host, port = self.emulator.start()  # raises ConfigError with the emulator's reason
        try:
            self._reported = (None, "")
            self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.create_subscription(Float64MultiArray, "~/external_torque", self._on_external_torque, 10)
            self.create_service(Trigger, "~/reset_safety_stop", self._on_reset)
            self.create_timer(float(values["diagnostics_period_s"]), self._publish_diagnostics)
        except BaseException:  # run_node() only destroys a node that was built: end the child here
            self.emulator.stop()
            raise
        self._log.info(f"FRI {config.fri_version} robot emulator on UDP {host}:{port} -> client "
                       f"{config.client_host}:{config.client_port}, send period {config.send_period_ms} ms, "
                       f"{config.client_command_mode} mode, K={list(config.stiffness_nm_per_rad)}")

    def _on_event(self, level: str, text: str) -> None:
        if not self.context.ok():
            return
        if level == "error":
            self._log.error(text)
        elif level == "warn":
            self._log.warn(text)
        else:
            self._log.info(text)

    def _on_emulator_exit(self, text: str) -> None:
        if self.context.ok():
            self._log.error(text)
        FriRobotNode.exit_code = 1
        self.context.try_shutdown()

    def _on_external_torque(self, msg: Float64MultiArray) -> None:
        try:
            self.emulator.set_external_torque(msg.data)
        except InputError as exc:
            suffix = self._throttle("external")
            if suffix is not None:
                self._log.error(f"~/external_torque refused: {exc}{suffix}")

    def _on_reset(self, request, response):
        self.emulator.reset_safety_stop()
        response.success = True
        response.message = "safety stop acknowledged"
        return response

    def _publish_diagnostics(self) -> None:
        if not self.context.ok():  # shutting down (SIGINT / SIGTERM): nothing to publish to
            return
        report = self.emulator.report()
        if report is None:
            return
        status = report.status
        state = (status.session_state, status.stop_reason)
        if state != self._reported:
            self._log.info(f"session {status.session_state}, quality {status.quality}"
                           + (f", safety stop: {status.stop_reason}" if status.stop_reason else ""))
            self._reported = state
        level = DiagnosticStatus.OK
        if status.safety_state != "NORMAL_OPERATION":
            level = DiagnosticStatus.ERROR
        elif status.session_state != "COMMANDING_ACTIVE":
            level = DiagnosticStatus.WARN
        values = {
            "session_state": status.session_state,
            "quality": status.quality,
            "safety_state": status.safety_state,
            "stop_reason": status.stop_reason,
            "sequence_counter": status.sequence_counter,
            "round_trip_p50_us": report.round_trip_p50_us,
            "round_trip_p99_us": report.round_trip_p99_us,
            "sim_time_s": round(report.sim_time_s, 3),
            "last_error": status.last_error,
            "emulator_pid": self.emulator.pid,
        }
        pacing = report.pacing
        values.update({f"pacing_{name}": getattr(pacing, name) for name in pacing.__dataclass_fields__})
        counters = status.counters
        values.update({name: getattr(counters, name) for name in counters.__dataclass_fields__})
        diag = DiagnosticStatus(level=level, name=f"{self.get_name()}: FRI robot emulator",
                                message=f"{status.session_state} / {status.quality}",
                                hardware_id="fri_robot_emulator")
        diag.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        array = DiagnosticArray(status=[diag])
        array.header.stamp = self.get_clock().now().to_msg()
        try:
            self._diag_pub.publish(array)
        except Exception:  # the context may go away between the check and the publish
            if self.context.ok():
                raise

    def destroy_node(self):
        self.emulator.stop()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(FriRobotNode, "fri_robot", args) or FriRobotNode.exit_code


if __name__ == "__main__":
    raise SystemExit(main())
