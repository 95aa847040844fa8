"""Faults in the closed loop: restarts of either side, a frozen simulator, CPU starvation.

No jump on re-activation: the controller holds the pose it finds and ramps the
stiffness in, so the first commands are the holding torque and the arm stays put.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus

from energy_aware_controller.model.robot_model import RobotModel
from energy_aware_controller.description import iiwa7_urdf_path
from energy_aware_controller.processes import running_node, start_node
from helpers import IIWA_CONFIG, WATCHDOG_LINE, assert_trip_within_bounds, wait_for_watchdog_trip
from ros_probe import Probe, ros_init

pytestmark = pytest.mark.ros

CONFIG = str(IIWA_CONFIG)
START = [0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0]
SIM_ARGS = ["--ros-args", "-p", "clock_mode:=lockstep", "-p", f"initial_positions_rad:={START}"]
CONTROLLER_ARGS = ["--ros-args", "--params-file", CONFIG, "-p", "use_sim_time:=true"]


@pytest.fixture
def ros():
    ros_init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def probes(ros):
    """Makes probes, each closed after the test whatever its outcome: a probe left open
    by a failed test would keep its writers (joint_states among them) in the graph for
    the tests after it."""
    made = []

    def make(name: str) -> Probe:
        made.append(Probe(name))
        return made[-1]
    yield make
    for probe in made:
        probe.close()


def gravity(q):
    return RobotModel.from_urdf(iiwa7_urdf_path()).gravity_torque_nm(np.asarray(q))


def wait_for_poses(probe, count, timeout_s=30.0):
    target = len(probe.poses) + count
    assert probe.spin_until(lambda: len(probe.poses) >= target, timeout_s)


def test_sim_restarted_while_the_controller_runs(probes):
    with running_node("controller", CONTROLLER_ARGS) as controller:
        probe = probes("restart_probe")
        sim = start_node("sim", SIM_ARGS)
        try:
            wait_for_poses(probe, 300)
            t0, start, orientation = probe.poses[-1]
            probe.send_goal(start + [0.0, 0.1, 0.0], orientation)
            assert probe.spin_until(lambda: probe.poses[-1][0] > t0 + 1.5, 60.0)
            moved = probe.poses[-1][1]
            assert np.linalg.norm(moved - start) > 0.05  # it went towards the goal
            # a stall of the lockstep loop on a loaded machine may have tripped the watchdog
            # already: the trip this test waits for is the one after the sim stops
            trips = len(WATCHDOG_LINE.findall(controller.output()))
        finally:
            sim.stop()
        wait_for_watchdog_trip(controller, probe, trips, 5.0)
        probe.spin_for(0.5)  # drain what was in flight
        efforts_before = len(probe.efforts)
        with running_node("sim", SIM_ARGS):  # back at its initial pose, time from 0
            wait_for_poses(probe, 500)
            assert controller.wait_for_output("resuming: holding the current pose", 5.0), controller.output()[-3000:]
            first = probe.efforts[efforts_before]
            # no jump: the first command after the restart is the holding torque
            np.testing.assert_allclose(first, gravity(START), atol=0.5)
            poses = [p[1] for p in probe.poses[-500:]]
            # and the arm stays where the new sim put it (the old goal was dropped)
            assert np.linalg.norm(poses[-1] - start) < 0.003


def test_controller_restarted_while_the_sim_runs(probes):
    with running_node("sim", SIM_ARGS):
        probe = probes("restart_probe_2")
        controller = start_node("controller", CONTROLLER_ARGS)
        try:
            wait_for_poses(probe, 300)
            t0, start, orientation = probe.poses[-1]
            probe.send_goal(start + [0.0, -0.1, 0.05], orientation)
            assert probe.spin_until(lambda: probe.poses[-1][0] > t0 + 1.5, 60.0)
            held = probe.poses[-1][1]
        finally:
            controller.stop()
        probe.spin_for(0.5)  # drain what was in flight
        efforts_before = len(probe.efforts)
        with running_node("controller", CONTROLLER_ARGS) as second:
            wait_for_poses(probe, 500, 60.0)
            assert second.wait_for_output("active: holding the current pose", 5.0)
            assert len(probe.efforts) > efforts_before
            # the new controller holds the arm where it finds it
            poses = np.array([p[1] for p in probe.poses[-500:]])
            assert np.linalg.norm(poses[-1] - held) < 0.01
            assert np.abs(np.diff(poses, axis=0)).max() < 1e-3  # no jump between ticks


def test_frozen_simulator_trips_the_watchdog_and_resumes(probes):
    with running_node("sim", SIM_ARGS) as sim, running_node("controller", CONTROLLER_ARGS) as controller:
        probe = probes("freeze_probe")
        wait_for_poses(probe, 300)
        trips = len(WATCHDOG_LINE.findall(controller.output()))
        os.killpg(sim.pid, signal.SIGSTOP)  # the sim process stops dead (as if starved)
        try:
            age_s, timeout_s = wait_for_watchdog_trip(controller, probe, trips, 5.0)
            assert_trip_within_bounds(age_s, timeout_s)
            assert probe.spin_until(lambda: probe.diagnostics and
                                    probe.diagnostics[-1].level == DiagnosticStatus.ERROR, 3.0)
        finally:
            os.killpg(sim.pid, signal.SIGCONT)
        wait_for_poses(probe, 300)
        assert controller.wait_for_output("resuming", 5.0)
        assert all(np.isfinite(e).all() for e in probe.efforts)


def test_cpu_starvation_degrades_and_says_so(probes):
    """Two busy processes on both cores: the real-time loop degrades, says so, keeps safe."""
    with running_node("sim", ["--ros-args", "-p", "clock_mode:=realtime",
                              "-p", f"initial_positions_rad:={START}"]) as sim, \
            running_node("controller", ["--ros-args", "--params-file", CONFIG,
                                        "-p", "watchdog_timeout_s:=0.02"]) as controller:
        probe = probes("starvation_probe")
        wait_for_poses(probe, 500)
        burners = [subprocess.Popen([sys.executable, "-c", "import time\nend = time.time() + 8\n"
                                     "while time.time() < end: pass"], start_new_session=True)
                   for _ in range(4)]
        try:
            probe.spin_for(6.0)  # the stimulus: the loop runs beside the burners for 6 s
        finally:
            for burner in burners:
                os.killpg(burner.pid, signal.SIGKILL)
                burner.wait()
        levels = [d.level for d in probe.diagnostics]
        messages = " ".join(d.message for d in probe.diagnostics)
        said_so = ("late" in messages or "not commanding" in messages
                   or "fell behind" in sim.output() or "stopped commanding" in controller.output())
        assert said_so, messages[-2000:]
        assert max(levels) >= DiagnosticStatus.WARN
        assert all(np.isfinite(e).all() for e in probe.efforts)
        assert sim.alive() and controller.alive()
