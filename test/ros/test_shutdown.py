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
