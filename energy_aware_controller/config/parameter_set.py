"""A parameter set made on the running controller node (ROS-free): the values it gives,
and the range check of the node's own parameters.

The node validates a set before it accepts it: the core values it gives must build a
controller (``config/controller_config.py``), the node's own (``config/node_parameters/controller.py``)
must lie in their ranges.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

from .parameter_spec import ParameterSpec


def values_after(core: Mapping[str, Any], local: Mapping[str, Any],
                 changes: Iterable[tuple[str, Any]]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(core values, node values) with ``changes`` ((name, value) pairs) made; arrays
    become lists; names of neither are left out."""
    core, local = dict(core), dict(local)
    for name, value in changes:
        if name in core:
            core[name] = list(value) if isinstance(value, (list, tuple)) else value
        elif name in local:
            local[name] = value
    return core, local


def out_of_range(values: Mapping[str, Any], specs: Iterable[ParameterSpec]) -> str:
    """Why the first ``double`` of ``values`` outside its spec's closed range is refused
    (``"name = value outside [minimum, maximum]"``), or "" when all are inside. Every
    name of ``values`` must have a spec."""
    spec_by_name = {s.name: s for s in specs}
    for name, value in values.items():
        spec = spec_by_name[name]
        if spec.type == "double" and not (spec.minimum <= value <= spec.maximum):
            return f"{name} = {value} outside [{spec.minimum}, {spec.maximum}]"
    return ""
