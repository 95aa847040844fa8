"""``fri_bridge``: the KUKA iiwa over FRI (UDP) as a ROS 2 node, an adapter.

A thin wrapper around :class:`energy_aware_controller.fri.client.fri_client.FriClient`, which
runs in a process of its own (:class:`~energy_aware_controller.fri.client.process.FriClientProcess`):
its loop answers every monitoring message itself from the most recent
``effort_commands`` (it never waits for the controller, nor for this node's
interpreter); this node feeds it commands through shared memory, publishes what it
reports and checks the gravity configuration. The client process dies with the node
(also on SIGKILL); if it dies first, the node logs why and exits with code 1.

Topics, parameters, diagnostics and the gravity check: README.md, section
"`fri_bridge` and `fri_robot`", and docs/real_robot.md.
"""
from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .node_support import Throttle, run_node
from .parameters import declare_specs
from ..config.node_parameters.fri_bridge import FRI_BRIDGE_PARAMETERS
from ..errors import ConfigError, InputError
from ..model.robot_model import RobotModel
from ..description import resolve_urdf
from ..fri.client.bridge_diagnostics import bridge_diagnostics
from ..fri.client.client_config import FriClientConfig
from ..fri.client.robot_sample import RobotSample
from ..fri.client.process import FriClientProcess
from ..fri.gravity import gravity_configuration_error
from ..fri.wire import NUMBER_OF_JOINTS
from .qos_profiles import BRIDGE_STATE_QOS, EFFORT_COMMAND_READER_QOS
from ..ros_wire.per_tick_messages import serialize_diagnostic_array


class FriBridgeNode(Node):
    """See module docstring."""

    exit_code = 0  # 1 once the client process died under the node; main() returns it

    def __init__(self):
        super().__init__("fri_bridge")
        values = declare_specs(self, FRI_BRIDGE_PARAMETERS)
        self._log = self.get_logger()
        self._throttle = Throttle()
        self._values = values
        self.joint_names = tuple(str(name) for name in values["joint_names"])
        if len(self.joint_names) != NUMBER_OF_JOINTS or len(set(self.joint_names)) != NUMBER_OF_JOINTS:
            raise ConfigError(f"joint_names must be {NUMBER_OF_JOINTS} distinct names, got {list(self.joint_names)}")
        urdf = resolve_urdf(values["robot_description_file"])
        robot = RobotModel.from_urdf(urdf)
        if robot.nq != NUMBER_OF_JOINTS:
            raise ConfigError(f"{urdf} has {robot.nq} joints; FRI arms have {NUMBER_OF_JOINTS}")
        self.config = FriClientConfig.from_parameters(values, robot.limits.effort_nm)
        realtime_priority = int(values["realtime_priority"])
        self._external_every_n = int(values["external_torque_every_n"])
        self._samples = 0
        self._state_msg = JointState(name=list(self.joint_names))
        self._external_msg = JointState(name=list(self.joint_names))
        self._state_pub = self.create_publisher(JointState, "joint_states", BRIDGE_STATE_QOS)
        self._external_pub = self.create_publisher(JointState, "~/external_torque", BRIDGE_STATE_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Float64MultiArray, "effort_commands", self._on_command,
                                 EFFORT_COMMAND_READER_QOS)

        self.client = FriClientProcess(self.config, urdf, on_sample=self._on_sample, on_event=self._on_event,
                                       on_exit=self._on_client_exit,
                                       report_period_s=min(0.05, float(values["diagnostics_period_s"]) / 2),
                                       realtime_priority=realtime_priority)
        self._gravity_status = "not checked yet"
        self._check_pending = None  # (future, time sent) of the read in flight
        self._gravity_reply_timeout_s = max(1.0, 2.0 * float(values["gravity_check_period_s"]))
        self._controller = self._resolve_controller(str(values["controller_node"]))
        if bool(values["gravity_check"]):
            self._param_client = self.create_client(GetParameters, f"{self._controller}/get_parameters")
            self.create_timer(float(values["gravity_check_period_s"]), self._check_gravity)
            self.client.set_torque_enabled(False, f"waiting for {self._controller}'s compensate_gravity")
        else:
            self._gravity_status = "check disabled (gravity_check=false)"
            self._log.warn("gravity_check=false: NOT verifying that the controller's compensate_gravity "
                           f"matches remove_gravity={self.config.remove_gravity}")
            self.client.set_torque_enabled(True)
        self.create_timer(float(values["diagnostics_period_s"]), self._publish_diagnostics)
        host, port = self.client.start()  # raises ConfigError with the child's reason
        try:
            remote = (f", robot {self.config.remote_host}:{self.config.remote_port or 'any port'}"
                      if self.config.remote_host else "")
            self._log.info(f"FRI {self.config.fri_version} client on UDP {host}:{port}{remote} (process "
                           f"{self.client.pid}); remove_gravity={self.config.remove_gravity}; "
                           f"joints {list(self.joint_names)}")
            if bool(values["gravity_check"]):
                self._check_gravity()
        except BaseException:  # run_node() only destroys a node that was built: end the child here
            self.client.stop()
            raise

    def _resolve_controller(self, name: str) -> str:
        if not name:
            raise ConfigError("controller_node must not be empty")
        if name.startswith("/"):
            return name.rstrip("/")
        namespace = self.get_namespace().rstrip("/")
        return f"{namespace}/{name}"

    # --- gravity configuration check ---

    def _check_gravity(self) -> None:
        pending = self._check_pending
        if pending is not None:
            future, sent = pending
            if time.monotonic() - sent < self._gravity_reply_timeout_s:
                return
            # a request or its reply was lost (a service's reply can fail to send under
            # load): give up on it and ask again, or the check would wait forever
            self._param_client.remove_pending_request(future)
            self._check_pending = None
            self._set_gravity_verdict(False, f"{self._controller} did not answer the compensate_gravity read "
                                             f"within {self._gravity_reply_timeout_s:.1f} s (asking again)")
        if not self._param_client.service_is_ready():
            self._set_gravity_verdict(False, f"controller node {self._controller} not found "
                                             "(no get_parameters service)")
            return
        future = self._param_client.call_async(GetParameters.Request(names=["compensate_gravity"]))
        self._check_pending = (future, time.monotonic())
        future.add_done_callback(self._on_gravity_reply)

    def _on_gravity_reply(self, future) -> None:
        if self._check_pending is None or self._check_pending[0] is not future:
            return  # a reply to a request given up on
        self._check_pending = None
        try:
            values = future.result().values
        except Exception as exc:  # service went away mid-call
            self._set_gravity_verdict(False, f"reading {self._controller}'s compensate_gravity failed: {exc}")
            return
        if len(values) != 1 or values[0].type != ParameterType.PARAMETER_BOOL:
            self._set_gravity_verdict(False, f"{self._controller} has no bool parameter compensate_gravity")
            return
        compensate = bool(values[0].bool_value)
        error = gravity_configuration_error(self.config.remove_gravity, compensate)
        self._set_gravity_verdict(not error, error or
                                  f"ok: {self._controller} compensate_gravity={compensate}, "
                                  f"remove_gravity={self.config.remove_gravity}")

    def _set_gravity_verdict(self, ok: bool, text: str) -> None:
        if text != self._gravity_status:
            if ok:
                self._log.info(f"gravity check: {text}")
            else:
                self._log.error(f"gravity check: {text}; sending zero overlay torque")
        self._gravity_status = text
        self.client.set_torque_enabled(ok, text)

    # --- inputs / outputs ---

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            self.client.set_torque_command(msg.data)
        except InputError as exc:
            suffix = self._throttle("command")
            if suffix is not None:
                self._log.error(f"effort_commands refused: {exc}; keeping the last command{suffix}")

    def _on_sample(self, sample: RobotSample) -> None:
        if not self.context.ok():  # shutting down: the socket thread may outlive the context
            return
        try:
            self._publish_sample(sample)
        except Exception as exc:  # the context may go away between the check and the publish
            if self.context.ok():
                suffix = self._throttle("publish")
                if suffix is not None:
                    self._log.error(f"publishing joint_states failed: {exc!r}{suffix}")

    def _publish_sample(self, sample: RobotSample) -> None:
        stamp = self.get_clock().now().to_msg()
        msg = self._state_msg
        msg.header.stamp = stamp
        msg.position = sample.position_rad.tolist()
        msg.velocity = sample.velocity_rad_per_s.tolist()
        msg.effort = sample.measured_torque_nm.tolist() if sample.measured_torque_nm is not None else []
        self._state_pub.publish(msg)
        self._samples += 1
        if sample.external_torque_nm is not None and self._samples % self._external_every_n == 0:
            external = self._external_msg
            external.header.stamp = stamp
            external.effort = sample.external_torque_nm.tolist()
            self._external_pub.publish(external)

    def _on_client_exit(self, text: str) -> None:
        """The client process ended under us: no replies go to the robot any more."""
        type(self).exit_code = 1
        self._log.error(f"{text}; shutting the bridge down")
        self.context.try_shutdown()

    def _on_event(self, level: str, text: str) -> None:
        if not self.context.ok():
            return
        if text.startswith("bad datagram") or text.startswith("cannot answer"):
            key = "bad-datagram"
        else:
            key = text[:40]
        suffix = "" if level == "info" else self._throttle(key)
        if suffix is None:
            return
        if level == "error":
            self._log.error(text + suffix)
        elif level == "warn":
            self._log.warn(text + suffix)
        else:
            self._log.info(text)

    def _publish_diagnostics(self) -> None:
        if not self.context.ok():  # shutting down (SIGINT / SIGTERM): nothing to publish to
            return
        diagnostics = bridge_diagnostics(self.config, self.client.report(), self._gravity_status,
                                         self.client.process_counters(), self.client.pid)
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        array = serialize_diagnostic_array(sec, nanosec, [
            (diagnostics.level, f"{self.get_name()}: FRI connection", diagnostics.message, "kuka_lbr_iiwa_fri",
             diagnostics.values)])
        try:
            self._diag_pub.publish(array)
        except Exception:  # the context may go away between the check and the publish
            if self.context.ok():
                raise

    def destroy_node(self):
        self.client.stop()
        super().destroy_node()


def main(args=None) -> int:
    # The reader thread publishing joint_states should get the interpreter soon after a
    # sample arrives, not after the default 5 ms switch interval of the executor thread.
    # (The FRI replies do not depend on it: they leave from the client process.)
    sys.setswitchinterval(1e-4)
    return run_node(FriBridgeNode, "fri_bridge", args) or FriBridgeNode.exit_code


if __name__ == "__main__":
    raise SystemExit(main())
