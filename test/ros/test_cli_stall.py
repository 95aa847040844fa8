"""Short-lived participants beside the real-time loop (what each ``ros2`` CLI call is) must
not stall it.

Fast DDS's shared-memory transport checks a peer's port when it first sends there, and
that check can sleep 333 ms in the sending thread with the participant's sending held.
A CLI call's participant gets its first messages from our nodes only once its reader or
service client appears, often over a second after it joined: the moment the check
sleeps. The nodes therefore run over UDPv4 only (nodes/node_support.py); with
``EAC_DDS_TRANSPORT=default`` (Fast DDS's shared memory) the stalls come back.

Judged by the controller's own diagnostics (``max_state_gap_ms``: the largest gap
between two states it handled, which a stalled sim and a stalled controller both show),
with a watchdog longer than any stall so that every gap is counted.
"""
from __future__ import annotations

import os
import time

import pytest
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.nodes.node_support import DDS_TRANSPORT_VARIABLE, choose_dds_transport
from energy_aware_controller.processes import running_node
from helpers import FASTDDS_UDP_PROFILE, FASTDDS_WRITER_PROFILE, IIWA_CONFIG
from ros_probe import DiagnosticsProbe, ros_init, spin_until

pytestmark = pytest.mark.ros

ROUNDS = 6
PARTICIPANTS_PER_ROUND = 8
# a participant's age when its reader and client appear: over a second (a CLI call first
# waits for discovery), spread over 0.8 s (the port check sleeps only in part of its cycle)
AGE_S = (1.2, 2.0)
# the largest state gap allowed: just below the 333 ms the shared-memory port check sleeps
# (with EAC_DDS_TRANSPORT=default this test's gaps exceed it), far above the usual gap of a
# few ms; a machine busy with other work may stall the real-time loop for up to a few
# hundred ms now and then
MAX_GAP_MS = 320.0


class ControllerDiagnostics(DiagnosticsProbe):
    """The controller's diagnostics values and the sim's status messages, by arrival."""

    def __init__(self):
        super().__init__("cli_stall_probe")

    def max_gap_ms(self, since: float) -> float:
        return max((float(v["max_state_gap_ms"]) for t, v in self.values_of("controller")
                    if t >= since and "max_state_gap_ms" in v), default=float("nan"))


class ShortLivedParticipant:
    """A participant of its own (an rclpy context), like one CLI call's."""

    def __init__(self, index: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(f"cli_like_{index}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.born = time.monotonic()
        self.client = None
        self.future = None

    def reach_in(self) -> None:
        """A reader of the sim's states and a parameter request to the controller."""
        self.node.create_subscription(JointState, "joint_states", lambda m: None,
                                      QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.client = self.node.create_client(GetParameters, "/controller/get_parameters")

    def spin_once(self) -> None:
        # the request goes out once the service is discovered, as the CLI's does (it waits
        # for the service first): one sent before would reach no server and stay unanswered
        if self.client is not None and self.future is None and self.client.service_is_ready():
            self.future = self.client.call_async(GetParameters.Request(names=["energy_limit_j"]))
        self.executor.spin_once(timeout_sec=0.0)

    def answered(self) -> bool:
        return self.future is not None and self.future.done() and self.future.result() is not None

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def spin_all(participants, probe, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for participant in participants:
            participant.spin_once()
        probe.executor.spin_once(timeout_sec=0.005)


def run_loop_beside_participants(node_env: dict) -> tuple[float, ControllerDiagnostics, str]:
    """Sim (real time) and controller with ``node_env``; ROUNDS rounds of short-lived
    participants beside them. Returns the largest state gap (ms), the probe, the sim's log."""
    ros_init()
    probe = ControllerDiagnostics()
    sim_args = ["--ros-args", "-p", "clock_mode:=realtime", "-p", "publish_every_n_steps:=2"]
    controller_args = ["--ros-args", "--params-file", str(IIWA_CONFIG), "-p", "loop_period_s:=0.002",
                       "-p", "loop_delay_ticks:=2", "-p", "watchdog_timeout_s:=2.0"]
    try:
        with running_node("sim", sim_args, env=node_env) as sim, \
                running_node("controller", controller_args, env=node_env) as controller:
            assert controller.wait_for_output("active: holding", 120.0), controller.output()
            assert spin_until(probe.executor, lambda: len(probe.values_of("controller")) >= 5, 30.0), (
                controller.output())
            probe.spin_for(1.0)  # a settle time: start-up is not what this test measures
            since = time.monotonic()
            answered = 0
            for round_index in range(ROUNDS):
                participants = []
                try:
                    for i in range(PARTICIPANTS_PER_ROUND):
                        participants.append(ShortLivedParticipant(round_index * PARTICIPANTS_PER_ROUND + i))
                        spin_all(participants, probe, 0.1)
                    for i, participant in enumerate(participants):
                        age_s = AGE_S[0] + (AGE_S[1] - AGE_S[0]) * i / (PARTICIPANTS_PER_ROUND - 1)
                        spin_all(participants, probe, max(0.0, participant.born + age_s - time.monotonic()))
                        participant.reach_in()
                    # each waits for the service and its answer as a CLI call does, at most 3 s
                    deadline = time.monotonic() + 3.0
                    while time.monotonic() < deadline and not all(p.answered() for p in participants):
                        spin_all(participants, probe, 0.05)
                    answered += sum(1 for p in participants if p.answered())
                finally:
                    for participant in participants:
                        participant.close()
                probe.spin_for(0.5)  # the stimulus's spacing: a pause between rounds
            probe.wait_for_more("controller")  # the last window's diagnostics
            assert sim.alive() and controller.alive()
            # the participants did reach the nodes: the controller answered them
            assert answered >= ROUNDS * PARTICIPANTS_PER_ROUND * 3 // 4, (answered, controller.output()[-2000:])
            return probe.max_gap_ms(since), probe, sim.output()
    finally:
        probe.close()
        rclpy.try_shutdown()


def test_short_lived_participants_do_not_stall_the_loop():
    max_gap_ms, probe, sim_log = run_loop_beside_participants({})
    assert "DDS transport: this host only, UDPv4 only" in sim_log, sim_log[:3000]
    sim_problems = [m for t, m, _ in probe.of("sim") if m != "running"]
    assert max_gap_ms <= MAX_GAP_MS, (f"largest state gap {max_gap_ms:.0f} ms beside {ROUNDS * PARTICIPANTS_PER_ROUND} "
                                      f"short-lived participants; sim said {sim_problems[-5:]}")


def test_the_running_nodes_use_no_shared_memory():
    """The process itself: no Fast DDS shared-memory segment mapped (Linux)."""
    if not os.path.isdir("/proc/self"):
        pytest.skip("needs /proc")
    ros_init()
    try:
        with running_node("sim", ["--ros-args", "-p", "clock_mode:=lockstep"]) as sim:
            assert sim.wait_for_output("DDS transport:", 60.0), sim.output()
            time.sleep(1.0)  # an observation window: time to map a segment it should not map
            with open(f"/proc/{sim.pid}/maps") as maps:
                shared = [line.split()[-1] for line in maps if "/dev/shm/fastrtps" in line]
            assert shared == [], shared
    finally:
        rclpy.try_shutdown()


PROFILE = str(FASTDDS_UDP_PROFILE)
WRITER_PROFILE = str(FASTDDS_WRITER_PROFILE)


@pytest.mark.parametrize("env, expected, changes", [
    ({}, "udp", {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "FASTRTPS_DEFAULT_PROFILES_FILE": WRITER_PROFILE}),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, "udp",
     {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "FASTRTPS_DEFAULT_PROFILES_FILE": WRITER_PROFILE}),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, "udp-localhost",
     {"FASTRTPS_DEFAULT_PROFILES_FILE": PROFILE, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}),
    ({"ROS_LOCALHOST_ONLY": "1"}, "udp-localhost",
     {"FASTRTPS_DEFAULT_PROFILES_FILE": PROFILE, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
      "ROS_LOCALHOST_ONLY": None}),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "10.0.0.2"}, "user", {}),
    ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/my/profile.xml"}, "user", {}),
    ({"FASTDDS_BUILTIN_TRANSPORTS": "SHM"}, "user", {}),
    ({DDS_TRANSPORT_VARIABLE: "default", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, "default", {}),
    ({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, "other-rmw", {}),
])
def test_the_transport_choice(env, expected, changes):
    before = dict(env)
    assert choose_dds_transport(env, localhost_profile=PROFILE, writer_profile=WRITER_PROFILE) == expected
    after = dict(before)
    for key, value in changes.items():
        if value is None:
            after.pop(key, None)
        else:
            after[key] = value
    assert env == after


def test_a_bad_transport_choice_is_named():
    with pytest.raises(ConfigError, match="EAC_DDS_TRANSPORT must be 'udp' or 'default', got 'shm'"):
        choose_dds_transport({DDS_TRANSPORT_VARIABLE: "shm"})
