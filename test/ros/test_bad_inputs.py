"""Bad input everywhere, against a running system: sim (lockstep) ⇄ controller, recorded.

One case per test: each gets a clear log line naming the value, every node keeps
running, no non-finite torque is ever published, and the recording made meanwhile
stays complete and readable (checked at the end). The FRI socket's garbage and
oversize datagrams are covered in test_fri_bridge.py; the recorder's unwritable path
and full disk in test_recorder.py / test_mcap_recording.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64MultiArray

from energy_aware_controller.control.controller import ENERGY_LABELS
from energy_aware_controller.processes import start_node
from helpers import IIWA_CONFIG
from ros_probe import JOINTS, Probe, ros_init

pytestmark = pytest.mark.ros

START = [0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0]
NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    ros_init()
    work = tmp_path_factory.mktemp("bad-inputs")
    sim = start_node("sim", ["--ros-args", "-p", "clock_mode:=lockstep", "-p", f"initial_positions_rad:={START}"])
    controller = start_node("controller", ["--ros-args", "--params-file", str(IIWA_CONFIG),
                                           "-p", "use_sim_time:=true", "-p", "watchdog_timeout_s:=2.0"])
    recorder = start_node("recorder", ["--ros-args", "-p", f"output_path:={work / 'bad.mcap'}",
                                       "-p", "use_sim_time:=true"])
    probe = Probe("bad_input_probe")
    probe.wrench_pub = probe.node.create_publisher(WrenchStamped, "external_wrench", 10)
    probe.effort_pub = probe.node.create_publisher(Float64MultiArray, "effort_commands", 10)
    probe.joint_torque_pub = probe.node.create_publisher(Float64MultiArray, "external_joint_torques", 10)
    try:
        assert probe.spin_until(lambda: len(probe.poses) > 200, 40.0), controller.output() + sim.output()
        yield {"sim": sim, "controller": controller, "recorder": recorder, "probe": probe, "work": work}
    finally:
        probe.close()
        for process in (recorder, controller, sim):
            process.stop()
        rclpy.try_shutdown()


def last_state(probe):
    t, _, _ = probe.poses[-1]
    return t


def bad_state(**kw):
    def send(probe):
        t = last_state(probe) + 1e-4
        probe.send_state(kw.get("q", START), kw.get("dq", [0.0] * 7), kw.get("t", t), names=kw.get("names"))
    return send


def stale_state(offset_s):
    def send(probe):
        probe.send_state(START, [0.0] * 7, last_state(probe) + offset_s)
    return send


def goal(position, quaternion, frame="link_0"):
    return lambda probe: probe.send_goal(position, quaternion, frame)


def wrench(body, force):
    def send(probe):
        message = WrenchStamped()
        message.header.frame_id = body
        message.wrench.force.x, message.wrench.force.y, message.wrench.force.z = force
        probe.wrench_pub.publish(message)
    return send


INJECTED_EFFORTS = []  # what the test itself sends on effort_commands (the probe hears it too)


def array(publisher_name, values):
    if publisher_name == "effort_pub":
        INJECTED_EFFORTS.append(np.array(values, dtype=float))
    return lambda probe: getattr(probe, publisher_name).publish(Float64MultiArray(data=values))


def controller_commands(probe):
    def injected(e):
        return any(e.shape == i.shape and np.array_equal(e, i, equal_nan=True) for i in INJECTED_EFFORTS)
    return [e for e in probe.efforts if not injected(e)]


def parameter_value(probe, name):
    """The controller's current value of ``name`` (its get_parameters service)."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    if not hasattr(probe, "get_parameters"):
        probe.get_parameters = probe.node.create_client(GetParameters, "/controller/get_parameters")
    assert probe.get_parameters.wait_for_service(timeout_sec=10.0)
    future = probe.get_parameters.call_async(GetParameters.Request(names=[name]))
    assert probe.spin_until(future.done, 10.0)
    value = parameter_value_to_python(future.result().values[0])
    return list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else value


def parameter(name, value):
    def send(probe):
        before = parameter_value(probe, name)
        result = probe.set_parameter(name, value)
        assert not result.successful, f"{name} = {value!r} was accepted"
        probe.last_reason = result.reason
        assert parameter_value(probe, name) == before, f"{name}: the old value {before!r} was not kept"
    return send


CASES = {
    # joint_states → controller
    "empty joint_states": ("controller", bad_state(names=[], q=[], dq=[]), "missing joints"),
    "missing joint": ("controller", bad_state(names=JOINTS[:6], q=START[:6], dq=[0.0] * 6), "missing joints ['A7']"),
    "unknown names only": ("controller", bad_state(names=[f"j{i}" for i in range(7)]), "missing joints"),
    "duplicate joint names": ("controller", bad_state(names=JOINTS[:6] + ["A2"]), "duplicate joint names ['A2']"),
    "NaN position": ("controller", bad_state(q=[0.0, NAN, 0, -1.8, 0, 1.5, 0]), "must be finite"),
    "inf velocity": ("controller", bad_state(dq=[0, 0, 0, INF, 0, 0, 0]), "dq must be finite"),
    "short position array": ("controller", bad_state(q=START[:5]), "5 positions"),
    "no velocities": ("controller", bad_state(dq=[]), "velocities are required"),
    "duplicated state (same stamp)": ("controller", stale_state(0.0), "does not advance"),
    "out-of-order state": ("controller", stale_state(-0.05), "does not advance"),
    # goal_pose → controller
    "goal in another frame": ("controller", goal([0.4, 0, 0.6], [0, 0, 0, 1], "world"), "frame_id 'world'"),
    "goal NaN position": ("controller", goal([0.4, NAN, 0.6], [0, 0, 0, 1]), "position must be 3 finite"),
    "goal zero quaternion": ("controller", goal([0.4, 0, 0.6], [0, 0, 0, 0]), "zero norm"),
    "goal inf quaternion": ("controller", goal([0.4, 0, 0.6], [INF, 0, 0, 1]), "must be 4 finite"),
    "goal non-unit quaternion": ("controller", goal([0.33, 0.0, 0.6], [0, 0, 0, 3.0]), "norm 3: normalised"),
    # effort_commands, external_wrench, external_joint_torques → sim
    "effort wrong length": ("sim", array("effort_pub", [0.0] * 3), "3 values, expected 7"),
    "effort NaN": ("sim", array("effort_pub", [NAN] * 7), "non-finite value"),
    "effort beyond limits": ("sim", array("effort_pub", [500.0] + [0.0] * 6), "clamped"),
    "wrench on unknown body": ("sim", wrench("link_42", (1.0, 0.0, 0.0)), "unknown body 'link_42'"),
    "wrench with empty frame": ("sim", wrench("", (1.0, 0.0, 0.0)), "frame_id is empty"),
    "wrench NaN force": ("sim", wrench("link_4", (NAN, 0.0, 0.0)), "must be finite"),
    "joint torques wrong length": ("sim", array("joint_torque_pub", [1.0, 2.0]), "must have 7 values"),
    "joint torques inf": ("sim", array("joint_torque_pub", [INF] + [0.0] * 6), "must be finite"),
    # parameters → controller (refused with the reason, old value kept)
    "negative stiffness": ("param", parameter("stiffness.translational_n_per_m", [-2000.0]), "positive definite"),
    "E_max zero": ("param", parameter("energy_limit_j", 0.0), "energy_limit_j"),
    "E_max negative": ("param", parameter("energy_limit_j", -1.0), "energy_limit_j"),
    "P_max zero": ("param", parameter("power_limit_w", 0.0), "power_limit_w"),
    "degenerate wall": ("param", parameter("walls.C1.corners_m", [0.5, 0.0, 0.5] * 4), "degenerate"),
    "non-planar wall": ("param", parameter("walls.C2.corners_m",
                                           [0.5, 1, 0.9, 0.5, -1, 0.9, -1, -1, 0.9, -1, 1, 1.2]), "planar"),
    "activation distance zero": ("param", parameter("walls.C3.activation_distance_m", 0.0), "activation"),
    "non-positive-definite damping": ("param", parameter("damping_nms_per_rad", [5.0, -1.0, 5, 5, 5, 5, 5]),
                                      "positive definite"),
    "wall on unknown point": ("param", parameter("walls.C1.points", ["link_4", "elbow"]), "unknown point"),
    "watchdog zero": ("param", parameter("watchdog_timeout_s", 0.0), "watchdog_timeout_s"),
    "string for a number": ("param", parameter("energy_limit_j", "two"), "Wrong parameter type"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_refused_and_everything_keeps_running(system, case):
    target, send, expected = CASES[case]
    probe = system["probe"]
    probe.spin_for(1.1)  # nodes throttle repeated lines to one per second and key
    marker = {name: len(system[name].output()) for name in ("sim", "controller")}
    send(probe)
    if target == "param":
        assert expected and expected.lower() in probe.last_reason.lower(), probe.last_reason
    else:
        process = system[target]
        assert probe.spin_until(lambda: expected in process.output()[marker[target]:], 5.0), \
            f"{case}: no line with {expected!r} in:\n{process.output()[marker[target]:][-2000:]}"
    probe.spin_for(0.3)  # an observation window: the nodes must survive the input in it
    for name in ("sim", "controller", "recorder"):
        assert system[name].alive(), f"{name} died on {case}:\n{system[name].output()[-3000:]}"
    commands = controller_commands(probe)
    assert commands and all(e.shape == (7,) and np.isfinite(e).all() for e in commands)
    assert np.isfinite(probe.energy[-1][:ENERGY_LABELS.index("min_wall_distance")]).all()


def test_zz_recording_made_meanwhile_is_complete(system):
    """Runs last (module order): nothing recorded was lost to the bad inputs."""
    probe = system["probe"]
    probe.spin_for(1.0)  # the stimulus: a last second of traffic to record after the bad inputs
    assert system["recorder"].stop() == 0
    from rosbags.highlevel import AnyReader

    with AnyReader([system["work"] / "bad.mcap"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        energy = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                  reader.messages(connections=[c for c in reader.connections if c.topic == "/controller/energy"])]
    assert counts.get("/joint_states", 0) > 1000
    assert counts.get("/controller/energy", 0) > 1000
    assert all(math.isfinite(v) for m in energy for v in m.data[:8])
