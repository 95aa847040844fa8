"""The QoS of every topic the nodes publish or subscribe, and why each is what it is.

Reliability decides who can connect: a reliable writer serves reliable and best-effort
readers, a best-effort reader takes any writer. The depths bound what a reader that
falls behind can still get repaired.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# sim's joint_states: keep last 2000, so a reliable subscriber that falls behind (a
# recorder on a busy machine, for up to ~1 s at a lockstep rate of 2 kHz) can still be
# repaired; readers that keep up never see the depth
SIM_STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
# fri_bridge's joint_states and ~/external_torque: reliable, keep last 10
BRIDGE_STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
# effort_commands as the sim and the bridge read them: best effort, so any publisher
# connects; keep last 10, so every command is looked at (a bad one gets its log line
# even when a good one follows at once)
EFFORT_COMMAND_READER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                       reliability=ReliabilityPolicy.BEST_EFFORT)
# effort_commands as the controller writes them: reliable, so reliable subscribers
# (ros2_control's forward effort controller, ``ros2 topic echo``) and best-effort ones
# (the sim) all connect; keep last 1: only the newest torque is worth sending again
EFFORT_COMMAND_WRITER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                       reliability=ReliabilityPolicy.RELIABLE)
# the controller's ~/energy, ~/current_pose, ~/constraints: keep last 2000, as the sim's
# states, for a reliable subscriber that falls behind
CONTROLLER_OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                                   reliability=ReliabilityPolicy.RELIABLE)
# goal_pose: reliable, keep all: a burst of stamped goals is queued, none dropped
GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
# ~/walls: latched (transient local), so RViz started later still gets the markers
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# the sim's external_wrench and external_joint_torques: reliable, keep all: inputs sent
# ahead of their stamps arrive in bursts (a whole experiment's pushes before it starts),
# none may be dropped while the executor is busy
PUSH_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
# /clock: reliable, keep last 1: only the newest time matters
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)
