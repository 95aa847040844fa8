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
    the middleware's 5000 untaken samples (Fast DDS's default resource limit for a keep-all
    reader); the sim's later states wait in its writer, unacknowledged. Ctrl-C then must not
    drop them: the sim waits for the reader to acknowledge them (the reader takes again after
    the signal), and the reader ends with the same last state as a reader that kept up."""
    import time

    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ros_probe import ros_init, spin_until

    def stamp_ns(msg: JointState) -> int:
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    ros_init()
    keeping_up, lagging = rclpy.create_node("flush_test_reader"), rclpy.create_node("flush_test_lagging_reader")
    kept: list[int] = []
    lagged: list[int] = []
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    keeping_up.create_subscription(JointState, "joint_states", lambda msg: kept.append(stamp_ns(msg)), keep_all)
    lagging.create_subscription(JointState, "joint_states", lambda msg: lagged.append(stamp_ns(msg)), keep_all)
    reading, taking = SingleThreadedExecutor(), SingleThreadedExecutor()
    reading.add_node(keeping_up)
    taking.add_node(lagging)
    sim = start_node("sim", [], log_dir=tmp_path)  # real time: a state every 1 ms, commanded or not
    try:
        # 500 states beyond what the lagging reader's middleware holds untaken
        assert spin_until(reading, lambda: len(kept) >= 5500, 60.0), (len(kept), sim.output())
        sim.signal_group(signal.SIGINT)
        deadline = time.monotonic() + 30.0
        while sim.alive() and time.monotonic() < deadline:  # the keeping-up reader's middleware acknowledges meanwhile
            taking.spin_once(timeout_sec=0.01)
        assert sim.popen.wait(timeout=5) == 0, sim.output()
        spin_until(reading, lambda: False, 0.5)  # what the keeping-up reader's middleware holds
        last_ns = kept[-1]
        # the lagging reader's middleware holds the rest; the sim is gone, nothing more can come
        spin_until(taking, lambda: bool(lagged) and lagged[-1] >= last_ns, 30.0)
    finally:
        sim.stop()
        reading.shutdown()
        taking.shutdown()
        keeping_up.destroy_node()
        lagging.destroy_node()
        rclpy.try_shutdown()
    received = np.unique(np.array(lagged))
    assert received.size and received[-1] == last_ns, (
        f"the lagging reader's last state is at {received[-1] / 1e9 if received.size else None} s, the "
        f"keeping-up reader's at {last_ns / 1e9} s ({received.size} states received)\n{sim.output()[-1500:]}")
    # the same states as the reader that kept up, from the lagging one's first on (a real-time
    # sim that falls behind drops states itself: gaps both readers see)
    expected = np.unique(np.array(kept))
    expected = expected[expected >= received[0]]
    missing = np.setdiff1d(expected, received)
    assert missing.size == 0 and received.size == expected.size, (
        f"the lagging reader misses {missing.size} states the keeping-up reader has, first at "
        f"{missing[:3] / 1e9} s")
    assert not bad_lines(sim.output()), sim.output()
