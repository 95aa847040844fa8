"""Clean edges: Ctrl-C (SIGINT) or SIGTERM of a running node prints no ERROR or FATAL
line, and the node exits 0, also in the middle of its busiest callbacks."""
from __future__ import annotations

import signal

import pytest

from helpers import IIWA_CONFIG
from energy_aware_controller.processes import start_node

pytestmark = pytest.mark.ros

START_TIMEOUT_S = 60.0


def bad_lines(log: str) -> list[str]:
    return [line for line in log.splitlines() if "[ERROR]" in line or "[FATAL]" in line or "Traceback" in line]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_nodes_stop_cleanly_in_a_running_loop(tmp_path, sig):
    """sim (lockstep) + controller + recorder + trajectory, closed loop at full speed; each
    node is stopped with ``sig`` while the loop runs, the controller first (while it is in
    its joint_states callback thousands of times a second), then the others."""
    sim = start_node("sim", ["--ros-args", "-p", "clock_mode:=lockstep"], log_dir=tmp_path)
    controller = recorder = trajectory = None
    try:
        assert sim.wait_for_output("brakes on until the first effort command", START_TIMEOUT_S), sim.output()
        controller = start_node("controller", ["--ros-args", "--params-file", str(IIWA_CONFIG)], log_dir=tmp_path)
        recorder = start_node("recorder", ["--ros-args", "-p", f"output_path:={tmp_path / 'run.mcap'}"],
                              log_dir=tmp_path)
        trajectory = start_node("trajectory", ["--ros-args", "-p", "use_sim_time:=true"], log_dir=tmp_path)
        assert controller.wait_for_output("active: holding", START_TIMEOUT_S), controller.output()
        assert sim.wait_for_output("brakes released", START_TIMEOUT_S), sim.output()
        assert recorder.wait_for_output("recording /joint_states (", START_TIMEOUT_S), recorder.output()
        assert controller.wait_for_output("goal received", START_TIMEOUT_S), controller.output()
        for node in (controller, trajectory, recorder, sim):
            node.signal_group(sig)
            assert node.popen.wait(timeout=30) == 0, node.output()
    finally:
        for node in (controller, trajectory, recorder, sim):
            if node is not None:
                node.stop()
    for node in (controller, trajectory, recorder, sim):
        assert not bad_lines(node.output()), f"{node.name}:\n{node.output()}"
    assert "closed recording:" in recorder.output()


def test_ctrl_c_of_a_realtime_pair_at_once_prints_no_error(tmp_path):
    """Ctrl-C in a terminal (or of ``ros2 launch``) reaches every node at the same moment:
    a real-time sim must not engage its brakes with an error because the controller
    stopped a moment before it."""
    sim = start_node("sim", ["--ros-args", "-r", "__ns:=/rt"], log_dir=tmp_path)
    controller = None
    try:
        assert sim.wait_for_output("brakes on until the first effort command", START_TIMEOUT_S), sim.output()
        controller = start_node("controller", ["--ros-args", "-r", "__ns:=/rt", "--params-file", str(IIWA_CONFIG)],
                                log_dir=tmp_path)
        assert sim.wait_for_output("brakes released", START_TIMEOUT_S), sim.output()
        controller.signal_group(signal.SIGINT)
        sim.signal_group(signal.SIGINT)
        assert controller.popen.wait(timeout=30) == 0, controller.output()
        assert sim.popen.wait(timeout=30) == 0, sim.output()
    finally:
        for node in (controller, sim):
            if node is not None:
                node.stop()
    for node in (controller, sim):
        assert not bad_lines(node.output()), f"{node.name}:\n{node.output()}"


def test_a_stopped_sim_first_delivers_its_last_states_to_a_lagging_reader(tmp_path):
    """A reader that takes nothing for a while (a busy recorder or plotter) holds at most
    the middleware's 5000 untaken samples; the sim's later states wait in its writer. Ctrl-C
    then must not drop them: the sim waits for the reader to acknowledge them (the reader
    takes again after the signal) and every state it published reaches the reader."""
    import time

    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from energy_aware_controller.description import iiwa7_urdf_path
    from energy_aware_controller.model.robot_model import RobotModel
    from ros_probe import ros_init, spin_until

    states = 6000  # 1000 beyond what the lagging reader's middleware holds untaken
    robot = RobotModel.from_urdf(iiwa7_urdf_path())
    ros_init()
    driver, lagging = rclpy.create_node("flush_test_driver"), rclpy.create_node("flush_test_lagging_reader")
    answered: list[int] = []  # stamps (ns) of the states the driver answered
    command_pub = driver.create_publisher(Float64MultiArray, "effort_commands", 10)

    def answer(msg: JointState) -> None:
        if len(answered) < states:
            answered.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            torque = robot.gravity_torque_nm(np.asarray(msg.position))
            command_pub.publish(Float64MultiArray(data=[float(v) for v in torque]))

    driver.create_subscription(JointState, "joint_states", answer,
                               QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    lagged: list[int] = []
    lagging.create_subscription(
        JointState, "joint_states",
        lambda msg: lagged.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec),
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    driving, taking = SingleThreadedExecutor(), SingleThreadedExecutor()
    driving.add_node(driver)
    taking.add_node(lagging)
    sim = start_node("sim", ["--ros-args", "-p", "clock_mode:=lockstep"], log_dir=tmp_path)
    try:
        assert spin_until(driving, lambda: len(answered) >= states, 120.0), (len(answered), sim.output())
        # the sim now waits for an answer that does not come: nothing newer than the last answered state
        last_published_ns = answered[-1] + 1_000_000
        sim.signal_group(signal.SIGINT)
        deadline = time.monotonic() + 30.0
        while sim.alive() and time.monotonic() < deadline:
            taking.spin_once(timeout_sec=0.01)
        assert sim.popen.wait(timeout=5) == 0, sim.output()
        # what the reader's middleware holds is taken one by one; the sim has gone, so what
        # it did not deliver can no longer come
        spin_until(taking, lambda: bool(lagged) and lagged[-1] >= last_published_ns, 30.0)
    finally:
        sim.stop()
        driving.shutdown()
        taking.shutdown()
        driver.destroy_node()
        lagging.destroy_node()
        rclpy.try_shutdown()
    received = np.unique(np.array(lagged))
    assert received.size and received[-1] == last_published_ns, (
        f"the lagging reader's last state is at {received[-1] / 1e9 if received.size else None} s, the sim's "
        f"last at {last_published_ns / 1e9} s ({received.size} states received)\n{sim.output()[-1500:]}")
    assert (np.diff(received) == 1_000_000).all(), "the lagging reader's states have gaps"
    assert not bad_lines(sim.output()), sim.output()
