"""An in-test rclpy node that records what nodes publish and talks to them."""
from __future__ import annotations

import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from energy_aware_controller.control.controller import ENERGY_LABELS
from energy_aware_controller.model.iiwa7 import IIWA7_JOINT_NAMES

JOINTS = list(IIWA7_JOINT_NAMES)


def ros_init() -> None:
    """rclpy.init() on a fresh context: a fixture whose set-up failed before its teardown
    (or a rerun of a flaky test) may have left the previous one initialised."""
    rclpy.try_shutdown()
    rclpy.init()


def spin_until(executor, predicate, timeout_s: float = 10.0) -> bool:
    """Spin ``executor`` in 10 ms slices until ``predicate()`` holds or ``timeout_s`` passes."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.01)
    return predicate()


class DiagnosticsProbe:
    """A node of its own that records every ``/diagnostics`` status as it arrives."""

    def __init__(self, name: str):
        self.node = Node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.records: list[tuple[float, str, str, dict]] = []  # (arrival, status name, message, values)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for status in msg.status:
            self.records.append((now, status.name, status.message, {kv.key: kv.value for kv in status.values}))

    def of(self, prefix: str) -> list[tuple[float, str, dict]]:
        """(arrival, message, values) of the statuses whose name starts with ``prefix``."""
        return [(t, message, values) for t, name, message, values in self.records if name.startswith(prefix)]

    def values_of(self, prefix: str) -> list[tuple[float, dict]]:
        """(arrival, values) of the statuses whose name starts with ``prefix``."""
        return [(t, values) for t, _, values in self.of(prefix)]

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for_more(self, prefix: str, count: int = 2, timeout_s: float = 10.0) -> None:
        """Spin until ``count`` more statuses named ``prefix`` have arrived; fails naming
        them if they do not within ``timeout_s``. Two more: the window in progress now has
        been published and received (the first to arrive may have been in flight)."""
        target = len(self.of(prefix)) + count
        assert spin_until(self.executor, lambda: len(self.of(prefix)) >= target, timeout_s), \
            f"timed out after {timeout_s} s waiting for {count} more {prefix!r} diagnostics"

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


class Probe:
    def __init__(self, name: str = "probe", controller: str = "/controller", context=None):
        self.node = Node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.controller = controller
        self.efforts: list[np.ndarray] = []
        self.energy: list[np.ndarray] = []
        self.energy_labels: str | None = None
        self.poses: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.constraints: list[np.ndarray] = []
        self.constraint_labels: list[str] = []
        self.diagnostics = []
        self.walls: list[MarkerArray] = []
        n = self.node
        n.create_subscription(Float64MultiArray, "effort_commands",
                              lambda m: self.efforts.append(np.array(m.data)), 100)
        n.create_subscription(Float64MultiArray, f"{controller}/energy", self._on_energy, 100)
        n.create_subscription(Float64MultiArray, f"{controller}/constraints", self._on_constraints, 100)
        n.create_subscription(PoseStamped, f"{controller}/current_pose", self._on_pose, 100)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        n.create_subscription(MarkerArray, f"{controller}/walls", self.walls.append, latched)
        self.goal_pub = n.create_publisher(PoseStamped, "goal_pose", 10)
        self.state_pub = n.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        self._parameters = n.create_client(SetParameters, f"{controller}/set_parameters")

    def _on_energy(self, m):
        self.energy_labels = m.layout.dim[0].label if m.layout.dim else None
        self.energy.append(np.array(m.data))

    def _on_constraints(self, m):
        self.constraint_labels = m.layout.dim[0].label.split(",")
        self.constraints.append(np.array(m.data))

    def _on_pose(self, m):
        p, o = m.pose.position, m.pose.orientation
        self.poses.append((stamp_s(m.header), np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])))

    def _on_diagnostics(self, m):
        self.diagnostics.extend(s for s in m.status if s.name.startswith("controller"))

    def spin_until(self, predicate, timeout_s: float = 10.0) -> bool:
        return spin_until(self.executor, predicate, timeout_s)

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def stored_energy(self) -> np.ndarray:
        e = np.array(self.energy)
        i = {label: k for k, label in enumerate(ENERGY_LABELS)}
        return e[:, i["T_kinetic"]] + e[:, i["lambda"]] * e[:, i["U_spring"]]

    def send_goal(self, position, quaternion_xyzw, frame_id: str = "link_0") -> None:
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = map(float, quaternion_xyzw)
        self.goal_pub.publish(msg)

    def send_state(self, q, dq, t_s: float, names=None, effort=None) -> None:
        msg = JointState()
        msg.header.stamp.sec = int(t_s)
        msg.header.stamp.nanosec = int(round((t_s - int(t_s)) * 1e9))
        msg.name = list(JOINTS if names is None else names)
        msg.position = [float(v) for v in q]
        msg.velocity = [float(v) for v in dq]
        msg.effort = [float(v) for v in (effort if effort is not None else [])]
        self.state_pub.publish(msg)

    def set_parameter(self, name: str, value, timeout_s: float = 10.0):
        """Set one parameter of the controller; returns the SetParametersResult."""
        if not self._parameters.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError("controller parameter service not available")
        pv = ParameterValue()
        if isinstance(value, bool):
            pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
        elif isinstance(value, float):
            pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, value
        elif isinstance(value, str):
            pv.type, pv.string_value = ParameterType.PARAMETER_STRING, value
        elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
            pv.type, pv.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, list(value)
        elif isinstance(value, list):
            pv.type, pv.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(v) for v in value]
        else:
            raise TypeError(value)
        future = self._parameters.call_async(SetParameters.Request(parameters=[ParameterMsg(name=name, value=pv)]))
        self.spin_until(future.done, timeout_s)
        return future.result().results[0]

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
