"""The rclpy adapter of the parameter schemas: typed ROS parameters that take what the ROS 2 tools send.

Every node lists its parameters once, ROS-free
(:class:`~energy_aware_controller.config.parameter_spec.ParameterSpec`, in
``energy_aware_controller/config/node_parameters``); :func:`declare_specs` declares them, each
with a descriptor carrying its description, unit, range and read-only flag.

rclpy infers a parameter's type from its default, and cannot declare a typed empty
array (``[]`` infers as a byte array), so a parameter whose default is ``[]``, declared
without a value, would have none: ``ros2 param get`` says "Parameter not set" and
``ros2 param dump`` prints nothing for the whole node (the get-parameters service
answers nothing when one requested name has no value). The command-line tools also
send values in the narrowest type that parses: ``2`` is an integer, ``[]`` a bool
array. Here every parameter is declared with its value and its static type, and a
value that means the same in another form is converted to the declared type, both in
overrides given at start (``-p``, ``--params-file``) and in later ``ros2 param set``:

* an integer for a double parameter, integers for a double array;
* an empty array of any element type for an array parameter.

Anything else of the wrong type is refused naming the parameter, the type it needs
and the value given.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.config.parameter_spec import ParameterSpec

Type = Parameter.Type

ARRAY_TYPES = (Type.BYTE_ARRAY, Type.BOOL_ARRAY, Type.INTEGER_ARRAY, Type.DOUBLE_ARRAY, Type.STRING_ARRAY)

ROS_TYPES = {
    "bool": Type.BOOL, "int": Type.INTEGER, "double": Type.DOUBLE, "string": Type.STRING,
    "double[]": Type.DOUBLE_ARRAY, "string[]": Type.STRING_ARRAY,
}
"""The schema's types (``ParameterSpec.type``) → ROS parameter types."""


def coerce_value(value: Any, wanted: Parameter.Type) -> tuple[bool, Any]:
    """``(True, value as wanted)`` when ``value`` means a value of type ``wanted``, else ``(False, None)``.

    Accepted besides ``wanted`` itself: an int (not a bool) for a DOUBLE, ints for a
    DOUBLE_ARRAY, and an empty sequence of any element type, or no value (what rcl
    makes of ``-p name:=[]``), for any array type.
    """
    if wanted in ARRAY_TYPES:
        if value is None:  # how rcl passes on ``-p name:=[]``
            return True, []
        if not isinstance(value, (list, tuple)) and not hasattr(value, "tolist"):
            return False, None
        items = list(value.tolist() if hasattr(value, "tolist") else value)
        if not items:
            return True, []
        if wanted == Type.DOUBLE_ARRAY and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                               for v in items):
            return True, [float(v) for v in items]
        return (True, items) if wanted.check(items) else (False, None)
    if wanted == Type.DOUBLE and isinstance(value, int) and not isinstance(value, bool):
        return True, float(value)
    return (True, value) if wanted.check(value) else (False, None)


def type_label(ros_type: Parameter.Type) -> str:
    return ros_type.name.lower().replace("_array", "[]")


def declare_typed(node: Node, name: str, ros_type: Parameter.Type, default: Any,
                  descriptor: ParameterDescriptor) -> Any:
    """Declare ``name`` of static type ``ros_type`` with a value; returns the value.

    The value is the override given at start (converted as the module docstring says)
    or ``default``. ``descriptor`` is the final one (read-only, ranges, description);
    its type is set here.

    Raises:
        ConfigError: the override has another type, naming parameter, type and value.
        rclpy.exceptions.ParameterException: the value is outside the descriptor's range.
    """
    # declared first with dynamic typing, so any override is taken as given (rclpy
    # would refuse it before we could convert it) ...
    interim = ParameterDescriptor(description=descriptor.description, dynamic_typing=True)
    given = node.declare_parameter(name, default, interim).value
    ok, value = coerce_value(given, ros_type)
    if not ok:
        raise ConfigError(f"parameter {name} must be of type {type_label(ros_type)}, got {given!r}")
    # ... then given its static type and final descriptor, with the converted value
    descriptor.type = ros_type.value
    node.set_descriptor(name, descriptor, alternative_value=Parameter(name, ros_type, value).get_parameter_value())
    return list(value) if ros_type in ARRAY_TYPES else value


def coercing_callback(types: Mapping[str, Parameter.Type] | Callable[[], Mapping[str, Parameter.Type]]):
    """A pre-set-parameters callback (``node.add_pre_set_parameters_callback``) converting
    ``ros2 param set`` values of the declared parameters in ``types`` as above; values it
    cannot convert pass unchanged, so rclpy refuses them naming the expected type."""

    def convert(parameters: list[Parameter]) -> list[Parameter]:
        table = types() if callable(types) else types
        result = []
        for parameter in parameters:
            wanted = table.get(parameter.name)
            if wanted is not None and parameter.type_ != wanted:
                ok, value = coerce_value(parameter.value, wanted)
                if ok:
                    parameter = Parameter(parameter.name, wanted, value)
            result.append(parameter)
        return result

    return convert


def descriptor_for(spec: ParameterSpec) -> ParameterDescriptor:
    """``spec``'s descriptor: description (with unit, range and choices), read-only unless
    ``runtime``, and the range of a ``double`` (both bounds) or of a read-only ``int``.

    A runtime ``int`` gets no IntegerRange: the node checks it when it validates the set
    (the controller's configuration names the bound it broke).
    """
    descriptor = ParameterDescriptor(type=ROS_TYPES[spec.type].value, description=spec.describe(),
                                     read_only=not spec.runtime)
    if spec.minimum is not None and spec.maximum is not None:
        if spec.type == "double":
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum),
                                                                  to_value=float(spec.maximum), step=0.0)]
        elif spec.type == "int" and not spec.runtime:
            descriptor.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum),
                                                     step=1)]
    return descriptor


def declare_spec(node: Node, spec: ParameterSpec, default: Any = None) -> Any:
    """Declare one parameter with its value (the override given at start, else ``default``,
    else the spec's default) and static type (an int is taken for a double and an empty
    array of any type for an array, as the module docstring says). Returns the value.

    A ``number_accepted`` string is declared with dynamic typing: its value is returned as
    given (``1.15`` a double), for the node to convert.

    Raises:
        ConfigError: a value of the wrong type or out of range, naming the parameter.
    """
    default = spec.default if default is None else default
    try:
        if spec.number_accepted:
            descriptor = ParameterDescriptor(description=spec.describe(), read_only=not spec.runtime,
                                             dynamic_typing=True)
            return node.declare_parameter(spec.name, default, descriptor).value
        return declare_typed(node, spec.name, ROS_TYPES[spec.type], default, descriptor_for(spec))
    except ConfigError:
        raise
    except Exception as exc:  # rclpy raises its own types for range/type violations
        raise ConfigError(f"parameter {spec.name}: {exc}") from exc


def declare_specs(node: Node, specs: Iterable[ParameterSpec], renamed: Mapping[str, str] | None = None) -> dict:
    """Declare every one of ``specs`` (:func:`declare_spec`); ``{name: value}``.

    ``renamed``: old name → new name. An old name given at start (``-p``, a parameter
    file) is still taken, for the new one unless that is given too, with a WARN naming
    the new name; the old one is then declared as well (read-only, same type), so
    ``ros2 param get`` shows what was given.
    """
    specs = list(specs)
    by_name = {spec.name: spec for spec in specs}
    defaults = {}
    # the overrides given at start (rclpy keeps them in the node; there is no public accessor)
    overrides = getattr(node, "_parameter_overrides", {})
    for old, new in (renamed or {}).items():
        if old not in overrides:
            continue
        spec = by_name[new]
        old_spec = ParameterSpec(old, spec.type, spec.default, f"deprecated name of {new}: use {new}", spec.unit,
                                 spec.minimum, spec.maximum, runtime=False, choices=spec.choices)
        value = declare_spec(node, old_spec)
        if new in overrides:
            node.get_logger().warning(f"parameter {old} is deprecated and ignored: {new} is given too (use {new} "
                                      "only)")
        else:
            node.get_logger().warning(f"parameter {old} is deprecated: use {new} (taking {old} = {value!r} for "
                                      f"{new})")
            defaults[new] = value
    return {spec.name: declare_spec(node, spec, defaults.get(spec.name)) for spec in specs}
