"""The ``sim`` node's parameters (``nodes/sim_node.py``). All are read-only except ``paused``."""
from __future__ import annotations

from ...model.iiwa7 import IIWA7_JOINT_NAMES, IIWA7_START_POSE_RAD
from ..parameter_spec import ParameterSpec
from ...sim.command_delay import MAX_DELAY_TICKS

CLOCK_MODES = ("realtime", "lockstep")

SIM_PARAMETERS = [
    ParameterSpec("robot_description_file", "string", "", "URDF of the arm; '' = the packaged KUKA LBR iiwa 7",
                  runtime=False),
    ParameterSpec("joint_names", "string[]", list(IIWA7_JOINT_NAMES),
                  "every actuated joint once; the order of effort_commands, external_joint_torques, "
                  "initial_positions_rad and joint_states", runtime=False),
    ParameterSpec("initial_positions_rad", "double[]", list(IIWA7_START_POSE_RAD),
                  "start configuration, one per joint; the default: flange at ~(0.42, 0, 0.60) m, elbow bent, "
                  "away from singularities and joint limits, inside the paper's walls", "rad", runtime=False),
    ParameterSpec("timestep_s", "double", 0.001, "physics step", "s", 0.0001, 0.01, runtime=False),
    ParameterSpec("publish_every_n_steps", "int", 1, "publish joint_states every N physics steps", "", 1, 1000,
                  runtime=False),
    ParameterSpec("clock_period_s", "double", 0.01,
                  "sim time between /clock messages, each sent with the joint state that reaches it; 0 = with "
                  "every joint state. Nodes on sim time see it advance in these steps (the trajectory node's "
                  "default 100 Hz matches)", "s", 0.0, 1.0, runtime=False),
    ParameterSpec("clock_mode", "string", "realtime",
                  "'realtime' (paced by the wall clock) or 'lockstep' (each publish waits for the answering "
                  "command)", runtime=False, choices=CLOCK_MODES),
    ParameterSpec("lockstep_timeout_s", "double", 0.1,
                  "lockstep: wall time without an answer after which the same state is published again (sim "
                  "time does not advance without one)", "s", 0.001, 60.0, runtime=False),
    ParameterSpec("paused", "bool", False,
                  "lockstep only, settable at run time (ros2 param set /sim paused false): hold sim time; the "
                  "state is published again every lockstep_timeout_s and answers are kept. Start paused, "
                  "connect every node, then run: nothing is lost to discovery"),
    ParameterSpec("command_timeout_s", "double", 0.05,
                  "sim time the states published since the last valid command may show unanswered (each at "
                  "most one period) before the brakes engage and hold the position; must exceed "
                  "publish_every_n_steps * timestep_s", "s", 0.001, 60.0, runtime=False),
    ParameterSpec("joint_damping_nms_per_rad", "double", 0.2, "viscous damping added to every joint",
                  "N m s/rad", 0.0, 100.0, runtime=False),
    ParameterSpec("armature_kgm2", "double", 0.01, "reflected rotor inertia added to every joint", "kg m^2",
                  0.0, 10.0, runtime=False),
    ParameterSpec("payload.mass_kg", "double", 0.0,
                  "tool payload: a point mass carried by the flange frame link_ee (the controller's default "
                  "ee_frame); the name payload_mass_kg is still taken, with a warning", "kg", 0.0, 50.0,
                  runtime=False),
    ParameterSpec("payload.com_in_ee_m", "double[]", [0.0, 0.0, 0.0],
                  "payload centre of mass in the flange frame link_ee; the name payload_com_in_flange_m is "
                  "still taken, with a warning", "m", runtime=False),
    ParameterSpec("viewer", "bool", False,
                  "open the MuJoCo viewer (needs a display: without one the node says so and runs headless)",
                  runtime=False),
    ParameterSpec("clock_topic", "string", "/clock",
                  "topic of the sim's clock; a relative name (e.g. 'clock') is in the node's namespace, so two "
                  "namespaced sims can share a domain (-r __ns:=/arm1 -p clock_topic:=clock; their "
                  "use_sim_time nodes then need -r /clock:=/arm1/clock)", runtime=False),
    ParameterSpec("diagnostics_period_s", "double", 0.5, "wall-time period of /diagnostics", "s", 0.1, 1.0,
                  runtime=False),
    ParameterSpec("command_delay_steps", "int", 0,
                  "the plant applies each effort command this many physics steps late (a transport delay, "
                  "sim/command_delay.py, to test the controller's delay margins: tell the controller the same "
                  "loop_delay_ticks); 0 = at once", "steps", 0, MAX_DELAY_TICKS, runtime=False),
    ParameterSpec("encoder_resolution_rad", "double", 0.0,
                  "joint_states positions rounded to this resolution and velocities differenced from them, "
                  "like a drive's encoders (sim/encoder_model.py, docs/plant_model.md); 0 = the exact state",
                  "rad", 0.0, 0.01, runtime=False),
    ParameterSpec("latency_log_file", "string", "",
                  "benchmarks: at shutdown write the wall times (s, perf_counter) of every state published "
                  "(when its publish returned) and every valid command received (when its callback began) to "
                  "this JSON file; '' = off", runtime=False),
]

RENAMED_PARAMETERS = {"payload_mass_kg": "payload.mass_kg", "payload_com_in_flange_m": "payload.com_in_ee_m"}
"""Old name → the name the sim and the controller share; the old one is still taken, with a warning."""
