"""The ``fri_robot`` node's parameters (the FRI robot emulator, ``nodes/fri_robot_node.py``); all read-only."""
from __future__ import annotations

from ...model.iiwa7 import IIWA7_FRI_EMULATOR_START_POSE_RAD
from ..parameter_spec import ParameterSpec
from ...fri.emulator.config import DEFAULT_ROBOT_PORT, EMULATED_COMMAND_MODES
from .fri_bridge import fri_version_spec

FRI_ROBOT_PARAMETERS = [
    fri_version_spec("FRI wire schema spoken"),
    ParameterSpec("send_period_ms", "int", 1, "FRI send period: one monitoring message every this many ms", "ms",
                  1, 10, runtime=False),
    ParameterSpec("receive_multiplier", "int", 1, "the client answers every N-th message (0 or 1 = every one)", "",
                  0, 100, runtime=False),
    ParameterSpec("client_host", "string", "127.0.0.1", "address of the FRI client (the bridge)", runtime=False),
    ParameterSpec("client_port", "int", 30200, "UDP port of the FRI client", "", 1, 65535, runtime=False),
    ParameterSpec("bind_host", "string", "127.0.0.1", "local address of the robot's UDP socket", runtime=False),
    ParameterSpec("bind_port", "int", DEFAULT_ROBOT_PORT,
                  "local UDP port the robot sends from, the source of every datagram (0 = any free port)", "",
                  0, 65535, runtime=False),
    ParameterSpec("client_command_mode", "string", "TORQUE",
                  "ClientCommandMode of the emulated application (others are refused)", runtime=False,
                  choices=EMULATED_COMMAND_MODES),
    ParameterSpec("stiffness_nm_per_rad", "double[]", [0.0] * 7,
                  "joint impedance stiffness K per joint; 0 = pure torque", "N m/rad", runtime=False),
    ParameterSpec("damping_nms_per_rad", "double[]", [0.0] * 7, "joint impedance damping D per joint",
                  "N m s/rad", runtime=False),
    ParameterSpec("initial_positions_rad", "double[]", list(IIWA7_FRI_EMULATOR_START_POSE_RAD),
                  "start configuration A1..A7", "rad", runtime=False),
    ParameterSpec("auto_start_commanding", "bool", True, "start the overlay (COMMANDING_WAIT) once MONITORING_READY",
                  runtime=False),
    ParameterSpec("commanding_delay_s", "double", 0.1, "time in MONITORING_READY before the overlay starts", "s",
                  0.0, 60.0, runtime=False),
    ParameterSpec("commanding_wait_cycles", "int", 10, "valid commands in COMMANDING_WAIT before COMMANDING_ACTIVE",
                  "", 1, 10000, runtime=False),
    ParameterSpec("quality_window", "int", 200,
                  "messages over which the share of timely replies sets the quality (>= 98 % EXCELLENT, >= 80 % "
                  "GOOD, >= 50 % FAIR)", "", 10, 100000, runtime=False),
    ParameterSpec("reply_deadline_cycles", "int", 1,
                  "a reply is timely if it arrives within this many send periods (1 = before the next message, "
                  "as the real robot)", "", 1, 1000, runtime=False),
    ParameterSpec("velocity_limit_factor", "double", 2.0,
                  "safety stop when commanded positions move faster than this times the joint velocity limit", "",
                  0.1, 100.0, runtime=False),
    ParameterSpec("loss_probability", "double", 0.0, "probability of dropping each datagram, both directions", "",
                  0.0, 1.0, runtime=False),
    ParameterSpec("duplicate_probability", "double", 0.0, "probability of sending a monitoring message twice", "",
                  0.0, 1.0, runtime=False),
    ParameterSpec("delay_s", "double", 0.0, "extra latency of every received command", "s", 0.0, 1.0,
                  runtime=False),
    ParameterSpec("seed", "int", 0, "random seed of the impairments", "", 0, 2**31 - 1, runtime=False),
    ParameterSpec("robot_description_file", "string", "", "URDF of the simulated arm; '' = the packaged iiwa 7",
                  runtime=False),
    ParameterSpec("diagnostics_period_s", "double", 0.5, "period of /diagnostics", "s", 0.05, 5.0, runtime=False),
    ParameterSpec("realtime_priority", "int", 40,
                  "SCHED_FIFO priority of the emulator process (1-98); 0 = normal scheduling. Without the "
                  "permission it runs normally and warns", "", 0, 98, runtime=False),
]
