"""The ``fri_bridge`` node's parameters (``nodes/fri_bridge_node.py``); all read-only."""
from __future__ import annotations

from ...model.iiwa7 import IIWA7_JOINT_NAMES
from ..parameter_spec import ParameterSpec
from ...fri.client.commands import POSITION_SOURCES
from ...fri.schema import SUPPORTED_VERSIONS


def fri_version_spec(description: str) -> ParameterSpec:
    """``fri_version``: a string, or a number as typed on the command line (``1.15``, ``3.0``)."""
    return ParameterSpec("fri_version", "string", "1.15", f"{description} (string or number; 3.0 = 2.7)",
                         runtime=False, choices=SUPPORTED_VERSIONS, number_accepted=True)


FRI_BRIDGE_PARAMETERS = [
    fri_version_spec("FRI wire schema of the robot's FRI version (1.14, 1.15 and 1.16 share one wire format)"),
    ParameterSpec("bind_host", "string", "0.0.0.0", "local address the UDP socket binds to", runtime=False),
    ParameterSpec("port", "int", 30200, "local UDP port (KUKA's default 30200; 0 = any free port)", "", 0, 65535,
                  runtime=False),
    ParameterSpec("remote_host", "string", "", "robot controller address; '' = accept any sender and reply to it",
                  runtime=False),
    ParameterSpec("remote_port", "int", 0, "robot's UDP port; 0 = reply to the port the datagram came from", "",
                  0, 65535, runtime=False),
    ParameterSpec("joint_names", "string[]", list(IIWA7_JOINT_NAMES),
                  "names of the 7 FRI joints A1..A7, in FRI order; order of effort_commands and joint_states",
                  runtime=False),
    ParameterSpec("robot_description_file", "string", "",
                  "URDF for g(q) and the torque limits; '' = the packaged iiwa 7", runtime=False),
    ParameterSpec("remove_gravity", "bool", True,
                  "send τ_cmd − g(q) (the controller adds g(q), the robot compensates gravity itself); false = "
                  "send τ_cmd unchanged", runtime=False),
    ParameterSpec("controller_node", "string", "controller",
                  "node whose compensate_gravity parameter is checked (relative names resolve in this node's "
                  "namespace)", runtime=False),
    ParameterSpec("gravity_check", "bool", True,
                  "refuse non-zero torques until the controller's compensate_gravity matches remove_gravity; "
                  "false = skip the check (warning)", runtime=False),
    ParameterSpec("gravity_check_period_s", "double", 2.0, "period of the gravity-configuration check", "s",
                  0.1, 60.0, runtime=False),
    ParameterSpec("command_timeout_s", "double", 0.05,
                  "age of the latest effort command after which zero overlay torque is sent", "s", 0.002, 10.0,
                  runtime=False),
    ParameterSpec("max_torque_rate_nm_per_s", "double", 5000.0, "slew limit of the sent torque per joint",
                  "N m/s", 1.0, 1e6, runtime=False),
    ParameterSpec("position_source", "string", "measured", "jointPosition sent in COMMANDING_ACTIVE",
                  runtime=False, choices=POSITION_SOURCES),
    ParameterSpec("velocity_filter_cutoff_hz", "double", 200.0,
                  "cut-off of the joint velocity low-pass (see Velocity below)", "Hz", 0.1, 1000.0,
                  runtime=False),
    ParameterSpec("connection_timeout_s", "double", 0.5, "no monitoring message for this long = connection lost",
                  "s", 0.01, 60.0, runtime=False),
    ParameterSpec("external_torque_every_n", "int", 10, "publish ~/external_torque with every N-th joint_states",
                  "", 1, 1000, runtime=False),
    ParameterSpec("busy_poll", "bool", False,
                  "poll the UDP socket without sleeping: lower turnaround, one CPU core busy (for a dedicated "
                  "FRI PC; needs realtime_priority 0)", runtime=False),
    ParameterSpec("realtime_priority", "int", 40,
                  "SCHED_FIFO priority of the FRI client process (1-98; below the kernel's interrupt threads at "
                  "50); 0 = normal scheduling. Without the permission it runs normally and warns", "", 0, 98,
                  runtime=False),
    ParameterSpec("diagnostics_period_s", "double", 0.1, "period of /diagnostics", "s", 0.02, 5.0, runtime=False),
]
