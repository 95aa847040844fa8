"""The ``trajectory`` node's parameters (``nodes/trajectory_node.py``); all read-only.

The node checks the ranges itself (naming the values), so none are declared here.
"""
from __future__ import annotations

from ..parameter_spec import ParameterSpec

TRAJECTORY_PARAMETERS = [
    ParameterSpec("trajectory", "string", "multi_cartesian_constraints",
                  "name of a packaged trajectory, config/trajectories/<name>.yaml", runtime=False),
    ParameterSpec("trajectory_file", "string", "",
                  "path of a trajectory YAML file; when set, 'trajectory' is ignored", runtime=False),
    ParameterSpec("rate_hz", "double", 100.0, "publication rate of goal_pose (> 0), on the node clock", "Hz",
                  runtime=False),
    ParameterSpec("frame_id", "string", "link_0", "header.frame_id of the goals: the robot's base frame",
                  runtime=False),
    ParameterSpec("loop", "bool", False, "start over after the last waypoint instead of holding it", runtime=False),
    ParameterSpec("lead_s", "double", 0.0,
                  "send each goal this long ahead of its time (>= 0): its stamp is the time it is for, and the "
                  "controller applies it at the tick that reaches the stamp, so goals act at the same ticks "
                  "whenever their messages arrive (the lockstep experiments send the whole trajectory ahead; "
                  "0 = publish each goal at its time)", "s", runtime=False),
    ParameterSpec("start_time_s", "double", -1.0,
                  "node-clock time of the trajectory's time zero; < 0 = the first tick", "s", runtime=False),
    ParameterSpec("wait_for_subscribers", "int", 0,
                  "start publishing once goal_pose has this many subscribers (e.g. 2: the controller and a "
                  "recorder), so that goals sent ahead are not sent to nobody", runtime=False),
]
