"""The controller's ROS parameters, declared from the core's one schema (core/config.py).

Every core parameter becomes a typed ROS parameter with its description, unit and
range; runtime-changeable ones are validated by building a new controller in the
node's on-set callback. Node-only parameters (watchdog, rates) are listed here.
"""
from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.config import ParameterSpec, parameter_specs

ROS_TYPES = {
    "bool": Parameter.Type.BOOL, "int": Parameter.Type.INTEGER, "double": Parameter.Type.DOUBLE,
    "string": Parameter.Type.STRING, "double[]": Parameter.Type.DOUBLE_ARRAY,
    "string[]": Parameter.Type.STRING_ARRAY,
}

NODE_PARAMETERS = [
    ParameterSpec("watchdog_timeout_s", "double", 0.05,
                  "stop commanding when joint_states stop for longer than this (wall time)", "s", 0.001, 10.0),
    ParameterSpec("diagnostics_period_s", "double", 0.1, "period of /diagnostics (wall time)", "s", 0.01, 10.0,
                  runtime=False),
    ParameterSpec("publish_current_pose", "bool", True,
                  "publish ~/current_pose every tick (while anyone subscribes)"),
    ParameterSpec("publish_constraints", "bool", True,
                  "publish ~/constraints (per-point wall distance and sigma, per-joint tau_JLA and tau_CC) "
                  "every tick (while anyone subscribes)"),
]


def descriptor_for(spec: ParameterSpec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(type=ROS_TYPES[spec.type].value, description=spec.describe(),
                                     read_only=not spec.runtime)
    if spec.type == "double" and spec.minimum is not None and spec.maximum is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum),
                                                              to_value=float(spec.maximum), step=0.0)]
    return descriptor


def declare_spec(node: Node, spec: ParameterSpec):
    """Declare one parameter; returns its value (the default when not overridden)."""
    descriptor = descriptor_for(spec)
    empty_list = isinstance(spec.default, list) and not spec.default
    if empty_list:  # rclpy cannot infer an array type from []: declare typed, uninitialised
        node.declare_parameter(spec.name, ROS_TYPES[spec.type], descriptor)
        try:
            return list(node.get_parameter(spec.name).value)
        except ParameterUninitializedException:
            return []
    value = node.get_parameter(node.declare_parameter(spec.name, spec.default, descriptor).name).value
    return list(value) if isinstance(value, (list, tuple)) or spec.type.endswith("[]") else value


def declare_controller_parameters(node: Node) -> tuple[dict, dict]:
    """(core parameter values, node parameter values), both flat ``{name: value}``.

    The point and wall blocks depend on ``points.names`` / ``walls.names``, so those
    two are declared first.
    """
    core = {}
    for spec in parameter_specs():
        core[spec.name] = declare_spec(node, spec)
    for spec in parameter_specs(core):
        if spec.name not in core:
            core[spec.name] = declare_spec(node, spec)
    local = {spec.name: declare_spec(node, spec) for spec in NODE_PARAMETERS}
    return core, local
