"""Parameter declaration shared by the two FRI nodes (``fri_bridge``, ``fri_robot``).

Each node keeps one table ``name: (default, description with unit, (min, max) or None)``;
every entry is declared read-only with its description and range, so
``ros2 param describe`` documents it and nothing declared is ignored.
"""
from __future__ import annotations

import time

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from ..core.errors import ConfigError


def descriptor(description: str, value_range) -> ParameterDescriptor:
    result = ParameterDescriptor(description=description, read_only=True)
    if value_range is not None:
        low, high = value_range
        if isinstance(low, int) and isinstance(high, int):
            result.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
        else:
            result.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return result


def declare_all(node: Node, table: dict) -> dict:
    """Declare every parameter of ``table``; returns ``{name: value}``.

    Raises:
        ConfigError: a value out of range or of the wrong type, naming the parameter.
    """
    values = {}
    for name, (default, description, value_range) in table.items():
        try:
            values[name] = node.declare_parameter(name, default, descriptor(description, value_range)).value
        except Exception as exc:  # rclpy raises its own types for range/type violations
            raise ConfigError(f"parameter {name}: {exc}") from exc
    return values


class Throttle:
    """At most one log line per key per period; counts what it swallowed.

    ``suffix = throttle(key)`` is None when the line is to be dropped, else the text to
    append (how many were dropped). The caller logs itself: rclpy refuses one call site
    logging at different severities.
    """

    def __init__(self, period_s: float = 1.0):
        self.period_s = period_s
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def __call__(self, key: str) -> str | None:
        now = time.monotonic()
        if now - self._last.get(key, float("-inf")) < self.period_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        suppressed = self._suppressed.pop(key, 0)
        self._last[key] = now
        return f" (+{suppressed} more like it)" if suppressed else ""
