"""``fri_robot``: a KUKA controller on the FRI wire, backed by MuJoCo (for tests and demos), an adapter.

A thin ROS wrapper around :class:`energy_aware_controller.fri.emulator.robot.FriRobotEmulator`
(the session state machine, the command modes' laws, safety stops and impairments are
documented there). The emulator runs in a process of its own
(:mod:`energy_aware_controller.fri.emulator.process`: SCHED_FIFO
``realtime_priority`` when allowed, send slots on the monotonic clock), so that its
send period does not depend on this node's interpreter; this node only forwards
commands and reports.

Ports, topics, services and parameters: README.md, section "`fri_bridge` and
`fri_robot`", and docs/real_robot.md.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .node_support import Throttle, run_node
from .parameters import declare_specs
from ..errors import ConfigError, InputError
from ..fri.emulator.config import EmulatorConfig
from ..fri.emulator.process import FriRobotEmulatorProcess
from ..config.node_parameters.fri_robot import FRI_ROBOT_PARAMETERS
from ..fri.schema import fri_version_of


class FriRobotNode(Node):
    exit_code = 0  # 1 once the emulator process died under the node; main() returns it

    def __init__(self):
        super().__init__("fri_robot")
        values = declare_specs(self, FRI_ROBOT_PARAMETERS)
        fri_version = fri_version_of(values["fri_version"])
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
