"""The ``controller`` node's parameters: the core's settings (``config/controller_config.py``) and the node's own."""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping

from ..controller_config import parameter_specs
from ..parameter_spec import ParameterSpec

NODE_PARAMETERS = [
    ParameterSpec("watchdog_timeout_s", "double", 0.05,
                  "stop commanding when joint_states stop for longer than this (wall time)", "s", 0.001, 10.0),
    ParameterSpec("goal_hold_timeout_s", "double", 2.0,
                  "after a stall (joint_states stopped past watchdog_timeout_s) of up to this long in state "
                  "time, the goal is kept if no joint moved more than goal_hold_tolerance_rad meanwhile (a "
                  "braked arm); a longer stall, or a moved arm, re-activates holding the pose found", "s",
                  0.0, 60.0),
    ParameterSpec("goal_hold_tolerance_rad", "double", 0.01,
                  "largest joint motion across a stall for which the goal is kept (see goal_hold_timeout_s)",
                  "rad", 0.0, 1.0),
    ParameterSpec("diagnostics_period_s", "double", 0.1, "period of /diagnostics (wall time)", "s", 0.01, 10.0,
                  runtime=False),
    ParameterSpec("publish_current_pose", "bool", True,
                  "publish ~/current_pose every tick (while anyone subscribes)"),
    ParameterSpec("publish_constraints", "bool", True,
                  "publish ~/constraints (per-point wall distance and sigma, per-joint tau_JLA and tau_CC) "
                  "every tick (while anyone subscribes)"),
]
"""The node's own parameters (watchdog, goal keeping, diagnostics, optional topics)."""


def controller_specs(values: Mapping[str, Any] | None = None) -> list[ParameterSpec]:
    """Every parameter the node declares: the core's (with a block per point and wall
    named in ``values``) and the node's own."""
    return parameter_specs(values) + NODE_PARAMETERS


def documented_specs() -> list[ParameterSpec]:
    """The specs as README.md documents them: one generic block ``points.<name>.*`` and
    ``walls.<name>.*``."""
    def generic(text: str) -> str:
        return (text.replace("points.P.", "points.<name>.").replace("walls.W.", "walls.<name>.")
                .replace("point P", "point <name>").replace("wall W", "wall <name>"))

    return [replace(spec, name=generic(spec.name), description=generic(spec.description))
            for spec in controller_specs({"points.names": ["P"], "walls.names": ["W"]})]
