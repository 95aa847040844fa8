"""The ``recorder`` node's parameters (``nodes/recorder_node.py``); all read-only.

The node checks the ranges itself (naming the values), so none are declared here.
"""
from __future__ import annotations

from ..parameter_spec import ParameterSpec

DEFAULT_TOPICS = ["joint_states", "effort_commands", "goal_pose", "controller/energy",
                  "controller/current_pose", "/diagnostics", "external_wrench", "/clock"]

RECORDER_PARAMETERS = [
    ParameterSpec("topics", "string[]", DEFAULT_TOPICS,
                  "topics to record; relative names resolve in the node's namespace. Topics that appear later "
                  "are recorded from then on", runtime=False),
    ParameterSpec("output_path", "string", "",
                  "recording file (.mcap appended if missing), or a directory (existing, or ending in '/', "
                  "created) for a timestamped eac_YYYYmmdd_HHMMSS.mcap; empty: that name in the current "
                  "directory", runtime=False),
    ParameterSpec("overwrite", "bool", False, "replace an existing output file instead of refusing to start",
                  runtime=False),
    ParameterSpec("chunk_size_kib", "int", 256, "close a chunk when its uncompressed size exceeds this (>= 1)",
                  "KiB", runtime=False),
    ParameterSpec("chunk_interval_s", "double", 0.5,
                  "close a chunk when it is this old (> 0): after SIGKILL at most this much recording is lost",
                  "s", runtime=False),
    ParameterSpec("compression", "string", "zstd", "chunk compression", runtime=False,
                  choices=("zstd", "lz4", "none")),
    ParameterSpec("queue_depth", "int", 0,
                  "subscription queue: 0 = keep all (the default: a recorder that falls behind holds everything "
                  "back-pressure allows, and whatever is still lost is reported lost); N >= 1 = keep the last N "
                  "(a queue that overflows drops messages unreported)", runtime=False),
    ParameterSpec("discovery_period_s", "double", 0.5,
                  "how often the ROS graph is checked for new publishers (wall clock, > 0)", "s", runtime=False),
    ParameterSpec("diagnostics_period_s", "double", 1.0,
                  "period of the recorder's /diagnostics status (wall clock, > 0)", "s", runtime=False),
]
