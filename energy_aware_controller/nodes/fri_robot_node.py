"""``fri_robot``: a KUKA controller on the FRI wire, backed by MuJoCo (for tests and demos).

A thin ROS wrapper around :class:`energy_aware_controller.fri.robot_emulator.FriRobotEmulator`
(see there for the session state machine, the TORQUE-mode law
``τ = g(q) + K (q_cmd − q) − D q̇ + τ_FRI``, safety stops and impairments). The
emulator runs in its own thread, paced by the wall clock; this node only reports.

Topics:

* publishes ``/diagnostics`` every ``diagnostics_period_s``: session state,
  quality, safety state, stop reason, counters (timely / late / missed replies,
  drops, duplicates, safety stops, overlay aborts), client round trip p50/p99 (µs).
* subscribes ``~/external_torque`` (std_msgs/Float64MultiArray, 7 values, N m):
  joint torques applied to the simulated arm by "the environment" until replaced.

Services:

* ``~/reset_safety_stop`` (std_srvs/Trigger): acknowledge a safety stop; the session
  reopens.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .node_support import Throttle, declare_read_only_parameters, run_node
from ..core.errors import ConfigError, InputError
from ..fri.robot_emulator import DEFAULT_INITIAL_POSITION_RAD, EmulatorConfig, FriRobotEmulator
from ..fri.schema import SUPPORTED_VERSIONS

PARAMETERS = {
    "fri_version": ("1.15", f"FRI wire schema spoken, one of {list(SUPPORTED_VERSIONS)}", None),
    "send_period_ms": (1, "FRI send period: one monitoring message every this many ms", (1, 10)),
    "receive_multiplier": (1, "the client answers every N-th message (0 or 1 = every one)", (0, 100)),
    "client_host": ("127.0.0.1", "address of the FRI client (the bridge)", None),
    "client_port": (30200, "UDP port of the FRI client", (1, 65535)),
    "bind_host": ("127.0.0.1", "local address of the robot's UDP socket", None),
    "bind_port": (0, "local UDP port of the robot (0 = any free port)", (0, 65535)),
    "client_command_mode": ("TORQUE", "ClientCommandMode of the emulated application "
                            "(TORQUE; POSITION / JOINT_POSITION and WRENCH only hold position)", None),
    "stiffness_nm_per_rad": ([0.0] * 7, "joint impedance stiffness K per joint (N m/rad); 0 = pure torque", None),
    "damping_nms_per_rad": ([0.0] * 7, "joint impedance damping D per joint (N m s/rad)", None),
    "initial_positions_rad": (list(DEFAULT_INITIAL_POSITION_RAD), "start configuration A1..A7 (rad)", None),
    "auto_start_commanding": (True, "start the overlay (COMMANDING_WAIT) once MONITORING_READY", None),
    "commanding_delay_s": (0.1, "time in MONITORING_READY before the overlay starts (s)", (0.0, 60.0)),
    "commanding_wait_cycles": (10, "valid commands in COMMANDING_WAIT before COMMANDING_ACTIVE", (1, 10000)),
    "quality_window": (200, "messages over which the share of timely replies sets the quality", (10, 100000)),
    "reply_deadline_cycles": (1, "a reply is timely if it arrives within this many send periods "
                              "(1 = before the next message, as the real robot)", (1, 1000)),
    "max_position_deviation_rad": (0.1, "safety stop when a commanded position is further than this "
                                   "from the measured one (rad)", (0.001, 3.0)),
    "velocity_limit_factor": (2.0, "safety stop when commanded positions move faster than this times "
                              "the joint velocity limit", (0.1, 100.0)),
    "loss_probability": (0.0, "probability of dropping each datagram, both directions", (0.0, 1.0)),
    "duplicate_probability": (0.0, "probability of sending a monitoring message twice", (0.0, 1.0)),
    "delay_s": (0.0, "extra latency of every received command (s)", (0.0, 1.0)),
    "seed": (0, "random seed of the impairments", (0, 2**31 - 1)),
    "robot_description_file": ("", "URDF of the simulated arm; '' = the packaged iiwa 7", None),
    "diagnostics_period_s": (0.5, "period of /diagnostics (s)", (0.05, 5.0)),
}


class FriRobotNode(Node):
    def __init__(self):
        super().__init__("fri_robot")
        values = declare_read_only_parameters(self, PARAMETERS)
        self._log = self.get_logger()
        self._throttle = Throttle()
        try:
            config = EmulatorConfig(
                fri_version=str(values["fri_version"]),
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
                max_position_deviation_rad=float(values["max_position_deviation_rad"]),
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
        self.emulator = FriRobotEmulator(config)
        self._reported = (None, "")
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Float64MultiArray, "~/external_torque", self._on_external_torque, 10)
        self.create_service(Trigger, "~/reset_safety_stop", self._on_reset)
        self.create_timer(float(values["diagnostics_period_s"]), self._publish_diagnostics)
        host, port = self.emulator.start()
        self._log.info(f"FRI {config.fri_version} robot emulator on UDP {host}:{port} -> client "
                       f"{config.client_host}:{config.client_port}, send period {config.send_period_ms} ms, "
                       f"{config.client_command_mode} mode, K={list(config.stiffness_nm_per_rad)}")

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
        status = self.emulator.status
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
            "round_trip_p50_us": self.emulator.latency.percentile_us(50),
            "round_trip_p99_us": self.emulator.latency.percentile_us(99),
            "sim_time_s": round(self.emulator.sim_time_s, 3),
            "last_error": status.last_error,
        }
        counters = status.counters
        values.update({name: getattr(counters, name) for name in counters.__dataclass_fields__})
        diag = DiagnosticStatus(level=level, name=f"{self.get_name()}: FRI robot emulator",
                                message=f"{status.session_state} / {status.quality}",
                                hardware_id="fri_robot_emulator")
        diag.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        array = DiagnosticArray(status=[diag])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

    def destroy_node(self):
        self.emulator.close()
        super().destroy_node()


def main(args=None) -> int:
    # the emulator thread keeps the send period; see fri_bridge
    sys.setswitchinterval(1e-4)
    return run_node(FriRobotNode, "fri_robot", args)


if __name__ == "__main__":
    raise SystemExit(main())
