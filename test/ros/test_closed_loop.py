"""sim ⇄ controller over real DDS in lockstep: goals reached, energy capped, walls kept, and
no joint oscillating: the run is recorded (the recorder node, as the experiments do) and
every joint judged with the experiments' criteria (tools/experiments/oscillation.py)."""
from __future__ import annotations

import numpy as np
import pytest
import rclpy

from energy_aware_controller.control.controller import EnergyAwareController
from energy_aware_controller.tools.experiments.criteria import joint_oscillation_criteria
from energy_aware_controller.tools.experiments.mcap_input import read_run
from energy_aware_controller.tools.experiments.scenario import Criteria
from energy_aware_controller.processes import running_node
from helpers import IIWA_CONFIG, IIWA_URDF
from ros_probe import Probe, ros_init

pytestmark = pytest.mark.ros

CONFIG = str(IIWA_CONFIG)
# every constrained point >= 0.16 m from every wall here, so that a 0.2 m move keeps the
# links out of the activation zones (a field there would, correctly, offset the goal)
START = "[0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0]"


@pytest.fixture
def loop(tmp_path):
    ros_init()
    recording = tmp_path / "closed_loop.mcap"
    with running_node("recorder", ["--ros-args", "-p", f"output_path:={recording}",
                                   "-p", "topics:=[joint_states, effort_commands]"]) as recorder, \
            running_node("sim", ["--ros-args", "-p", "clock_mode:=lockstep",
                                 "-p", f"initial_positions_rad:={START}"]) as sim, \
            running_node("controller", ["--ros-args", "--params-file", CONFIG, "-p", "use_sim_time:=true"]) as ctl:
        probe = Probe("closed_loop_probe")
        probe.recorder, probe.recording = recorder, recording
        assert probe.spin_until(lambda: len(probe.poses) > 100, 30.0), ctl.output() + sim.output()
        assert recorder.wait_for_output("recording /effort_commands (", 30.0), recorder.output()
        yield sim, ctl, probe
        probe.close()
    rclpy.try_shutdown()


def run_until_sim_time(probe, t_end_s, timeout_s=60.0):
    assert probe.spin_until(lambda: probe.poses[-1][0] >= t_end_s, timeout_s), probe.poses[-1][0]


def assert_no_joint_oscillates(probe):
    """Close the recording and judge every joint as the experiments do: velocity
    reversals in its joint-limit field, velocity and commanded torque (effort_commands)
    above 5 Hz over the run."""
    assert probe.recorder.stop() == 0, probe.recorder.output()
    run = read_run(probe.recording)
    # effort_commands keep only their last message (the control path wants the newest torque,
    # not repairs of old ones), so a recorder on a loaded machine misses some: enough remain
    assert len(run.joint_positions) > 3000 and len(run.effort_commands) > 1000, \
        (len(run.joint_positions), len(run.effort_commands))
    field = EnergyAwareController.from_yaml(CONFIG, urdf_path=IIWA_URDF).joint_limit_field
    names = run.joint_names
    judged = joint_oscillation_criteria(run, Criteria(), dict(zip(names, field.lower_rad)),
                                        dict(zip(names, field.upper_rad)),
                                        float(np.min(field.activation_distance_rad)))
    assert len(judged) == 3 * len(names)
    failed = [f"{c.name}: {c.measured:.4g} > {c.threshold}" for c in judged if not c.passed]
    assert not failed, failed


def test_goal_twenty_centimetres_away_reached_with_energy_capped(loop):
    sim, ctl, probe = loop
    t0, start, orientation = probe.poses[-1]
    goal = start + np.array([0.0, 0.2, 0.0])
    probe.send_goal(goal, orientation)
    run_until_sim_time(probe, t0 + 6.0)
    error = np.linalg.norm(probe.poses[-1][1] - goal)
    assert error < 0.005, f"flange {probe.poses[-1][1]} is {1000 * error:.1f} mm from the goal {goal}"
    stored = probe.stored_energy()
    assert stored.max() <= 2.0 * 1.01, stored.max()
    assert ctl.alive() and sim.alive()
    assert_no_joint_oscillates(probe)


def test_wall_across_the_path_keeps_every_point_on_the_allowed_side(loop):
    sim, ctl, probe = loop
    t0, start, orientation = probe.poses[-1]
    goal = np.array([0.7, 0.0, start[2]])  # 0.2 m beyond C1 (x = 0.5)
    probe.send_goal(goal, orientation)
    run_until_sim_time(probe, t0 + 5.0)
    labels = probe.constraint_labels
    distances = np.array([c[[i for i, label in enumerate(labels) if label.startswith("distance:")]]
                          for c in probe.constraints])
    assert distances.min() > 0.0, f"a point crossed a wall: {distances.min():.4f} m"
    assert max(p[1][0] for p in probe.poses) < 0.5
    # the wall, not a lack of effort, stops it: it got into the activation zone
    assert distances.min() < 0.05
    assert probe.poses[-1][1][0] > start[0]
    assert_no_joint_oscillates(probe)
