"""sim ⇄ controller over real DDS in lockstep: goals reached, energy capped, walls kept."""
from __future__ import annotations

import numpy as np
import pytest
import rclpy

from process_harness import running_node
from ros_probe import Probe, ros_init

pytestmark = pytest.mark.ros

CONFIG = "config/iiwa7.yaml"
# every constrained point >= 0.16 m from every wall here, so that a 0.2 m move keeps the
# links out of the activation zones (a field there would, correctly, offset the goal)
START = "[0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0]"


@pytest.fixture
def loop():
    ros_init()
    with running_node("sim", ["--ros-args", "-p", "clock_mode:=lockstep",
                              "-p", f"initial_positions_rad:={START}"]) as sim, \
            running_node("controller", ["--ros-args", "--params-file", CONFIG, "-p", "use_sim_time:=true"]) as ctl:
        probe = Probe("closed_loop_probe")
        assert probe.spin_until(lambda: len(probe.poses) > 100, 30.0), ctl.output() + sim.output()
        yield sim, ctl, probe
        probe.close()
    rclpy.try_shutdown()


def run_until_sim_time(probe, t_end_s, timeout_s=60.0):
    assert probe.spin_until(lambda: probe.poses[-1][0] >= t_end_s, timeout_s), probe.poses[-1][0]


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


def test_wall_across_the_path_keeps_every_point_on_the_allowed_side(loop):
    sim, ctl, probe = loop
    t0, start, orientation = probe.poses[-1]
    goal = np.array([0.7, 0.0, start[2]])  # 0.2 m beyond C1 (x = 0.5)
    probe.send_goal(goal, orientation)
    run_until_sim_time(probe, t0 + 5.0)
    labels = probe.constraint_labels
    distances = np.array([c[[i for i, l in enumerate(labels) if l.startswith("distance:")]]
                          for c in probe.constraints])
    assert distances.min() > 0.0, f"a point crossed a wall: {distances.min():.4f} m"
    assert max(p[1][0] for p in probe.poses) < 0.5
    # the wall, not a lack of effort, stops it: it got into the activation zone
    assert distances.min() < 0.05
    assert probe.poses[-1][1][0] > start[0]
