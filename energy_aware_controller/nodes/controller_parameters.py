"""The controller's ROS parameters, declared from its schema (``config/node_parameters/controller.py``).

Every core parameter (``config/controller_config.py``) and every node parameter becomes a typed ROS
parameter with its description, unit and range, and a value (empty arrays too, so
``ros2 param dump`` and ``get`` show every one); runtime-changeable ones are validated
by the node when they are set. ``ros2 param set`` values are converted to the declared
type where they mean the same (``2`` for 2.0, ``[]`` for an empty array; parameters.py).
"""
from __future__ import annotations

from rclpy.node import Node

from ..config.controller_config import parameter_specs
from ..config.node_parameters.controller import NODE_PARAMETERS, controller_specs
from .parameters import ROS_TYPES, coercing_callback, declare_spec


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
    types = {spec.name: ROS_TYPES[spec.type] for spec in controller_specs(core)}
    node.add_pre_set_parameters_callback(coercing_callback(types))
    return core, local
