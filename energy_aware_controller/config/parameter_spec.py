"""One parameter of a node, declared once: name, type, default, description, unit, range or choices.

Every node of the package lists its parameters as :class:`ParameterSpec` (the controller's
core settings in :mod:`.controller_config`, each node's own in ``energy_aware_controller/config/node_parameters``).
The same list gives the ROS declaration (``nodes/parameters.py`` turns it into typed
parameters with descriptors and ranges), the checks of :func:`check_value` and the
README's tables (:func:`markdown_table`). ROS-free.

Types: ``bool``, ``int``, ``double``, ``string``, ``double[]``, ``string[]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from ..errors import ConfigError

TYPES = ("bool", "int", "double", "string", "double[]", "string[]")


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter (see the module docstring).

    ``minimum`` / ``maximum``: the closed range of an ``int`` or ``double``; ``choices``:
    the values a ``string`` may take; ``runtime``: may be changed while the node runs
    (``ros2 param set``), else read-only; ``number_accepted``: a ``string`` parameter that
    also takes a number as typed on the command line (``fri_version:=1.15``), declared
    with dynamic typing and converted by the node.
    """

    name: str
    type: str
    default: Any
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    runtime: bool = True
    choices: tuple = ()
    number_accepted: bool = False

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ConfigError(f"parameter {self.name}: type {self.type!r} is not one of {TYPES}")

    def describe(self) -> str:
        """The description with the unit, the range and the choices appended."""
        text = self.description
        if self.unit:
            text += f" [{self.unit}]"
        if self.minimum is not None or self.maximum is not None:
            text += f" (range {self.minimum if self.minimum is not None else '-inf'}.." \
                    f"{self.maximum if self.maximum is not None else 'inf'})"
        if self.choices:
            text += f" (one of {', '.join(repr(c) for c in self.choices)})"
        return text


def check_value(spec: ParameterSpec, value: Any) -> Any:
    """``value`` converted to ``spec``'s type (ints for a double, any sequence for an array).

    Raises:
        ConfigError: of the wrong type, not finite, out of range or not one of the
            choices, naming the parameter and the value.
    """
    kind = spec.type
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f"parameter {spec.name} must be true/false, got {value!r}")
        return bool(value)
    if kind == "string":
        if not isinstance(value, str):
            raise ConfigError(f"parameter {spec.name} must be a string, got {value!r}")
        if spec.choices and value not in spec.choices:
            raise ConfigError(f"parameter {spec.name} must be one of {list(spec.choices)}, got {value!r}")
        return value
    if kind == "string[]":
        if isinstance(value, str) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"parameter {spec.name} must be a list of strings, got {value!r}")
        return [str(v) for v in value]
    if kind in ("double", "int"):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ConfigError(f"parameter {spec.name} must be a number, got {value!r}")
        number = float(value)
        if not math.isfinite(number):
            raise ConfigError(f"parameter {spec.name} must be finite, got {value!r}")
        if kind == "int" and not number.is_integer():
            raise ConfigError(f"parameter {spec.name} must be a whole number, got {value!r}")
        if spec.minimum is not None and number < spec.minimum:
            raise ConfigError(f"parameter {spec.name} = {value!r} is below its minimum {spec.minimum}")
        if spec.maximum is not None and number > spec.maximum:
            raise ConfigError(f"parameter {spec.name} = {value!r} is above its maximum {spec.maximum}")
        return int(number) if kind == "int" else number
    if kind == "double[]":
        if isinstance(value, (str, bytes)):
            raise ConfigError(f"parameter {spec.name} must be a list of numbers, got {value!r}")
        values = list(value) if not np.isscalar(value) else [value]
        for v in values:
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ConfigError(f"parameter {spec.name} must be a list of numbers, got {value!r}")
        array = [float(v) for v in values]
        if not all(math.isfinite(v) for v in array):
            raise ConfigError(f"parameter {spec.name} must be finite, got {array}")
        return array
    raise AssertionError(kind)  # pragma: no cover


TABLE_HEADER = ("| parameter | type | default | unit | runtime | description |\n"
                "|---|---|---|---|---|---|")


def markdown_row(spec: ParameterSpec) -> str:
    """One row of :data:`TABLE_HEADER`'s table."""
    default = repr(spec.default) if isinstance(spec.default, str) else spec.default
    return (f"| `{spec.name}` | {spec.type} | `{default}` | {spec.unit} | "
            f"{'yes' if spec.runtime else 'no'} | {spec.describe().replace('|', '/')} |")


def markdown_table(specs: Iterable[ParameterSpec]) -> str:
    """The parameter reference of ``specs`` as a Markdown table (README.md's)."""
    return "\n".join([TABLE_HEADER, *(markdown_row(spec) for spec in specs)])
