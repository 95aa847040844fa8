"""Declaring a node's parameters from one table of (default, description)."""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from energy_aware_controller.core.errors import ConfigError


def declare_parameters(node: Node, table: dict) -> dict:
    """Declare ``table``'s read-only parameters; their values, floats accepted as ints too.

    Raises:
        ConfigError: a float parameter was given something that is not a number.
    """
    values = {}
    for name, (default, description) in table.items():
        is_float = isinstance(default, float)
        node.declare_parameter(name, default, ParameterDescriptor(
            description=description, read_only=True, dynamic_typing=is_float))
        value = node.get_parameter(name).value
        if is_float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"parameter {name} must be a number, got {value!r}")
            value = float(value)
        values[name] = value
    return values

