"""Trajectory sampling (linear position, slerp orientation) and YAML validation."""
import math

import numpy as np
import pytest
import yaml

from energy_aware_controller.errors import ConfigError
from energy_aware_controller.trajectory import (PoseTrajectory, load_trajectory,
                                                named_trajectory_path, slerp)

pytestmark = pytest.mark.core

IDENTITY = [0.0, 0.0, 0.0, 1.0]
ABOUT_Z_90 = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]


def trajectory(*waypoints, **extra):
    return PoseTrajectory.from_dict({"waypoints": list(waypoints), **extra})


def quaternion_about_z(angle_rad):
    return np.array([0.0, 0.0, math.sin(angle_rad / 2), math.cos(angle_rad / 2)])


def same_rotation(q_a, q_b):
    return abs(abs(float(np.dot(q_a, q_b))) - 1.0) < 1e-9


def test_position_is_linear_between_waypoints_and_holds_outside():
    traj = trajectory({"time": 1.0, "position": [0, 0, 0], "orientation": IDENTITY},
                      {"time": 3.0, "position": [2, -4, 6], "orientation": IDENTITY})
    assert traj.sample(2.0)[0] == pytest.approx([1, -2, 3])
    assert traj.sample(2.5)[0] == pytest.approx([1.5, -3, 4.5])
    assert traj.sample(0.0)[0] == pytest.approx([0, 0, 0])
    assert traj.sample(10.0)[0] == pytest.approx([2, -4, 6])


def test_slerp_moves_at_constant_angular_rate_about_the_fixed_axis():
    for s in (0.0, 0.25, 0.5, 0.9, 1.0):
        q = slerp(IDENTITY, ABOUT_Z_90, s)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert same_rotation(q, quaternion_about_z(s * math.pi / 2))


def test_slerp_takes_the_short_way_when_quaternions_have_opposite_signs():
    q_end = -quaternion_about_z(math.pi / 2)  # same rotation as +90 deg about z
    assert same_rotation(slerp(IDENTITY, q_end, 0.5), quaternion_about_z(math.pi / 4))


def test_slerp_of_nearly_equal_quaternions_is_finite_and_unit():
    q = slerp(IDENTITY, quaternion_about_z(1e-8), 0.5)
    assert np.all(np.isfinite(q)) and np.linalg.norm(q) == pytest.approx(1.0)


def test_orientation_is_slerped_between_waypoints():
    traj = trajectory({"time": 0.0, "position": [0, 0, 0], "orientation": IDENTITY},
                      {"time": 2.0, "position": [0, 0, 0], "orientation": ABOUT_Z_90})
    assert same_rotation(traj.sample(1.0)[1], quaternion_about_z(math.pi / 4))


def test_loop_starts_over_and_default_orientation_applies():
    traj = trajectory({"time": 0.0, "position": [0, 0, 0]}, {"time": 2.0, "position": [2, 0, 0]},
                      orientation=IDENTITY)
    assert traj.sample(2.5, loop=True)[0] == pytest.approx([0.5, 0, 0])
    assert traj.sample(2.5, loop=False)[0] == pytest.approx([2, 0, 0])
    assert traj.sample(0.3)[1] == pytest.approx(IDENTITY)


def test_quaternions_are_normalised_within_tolerance():
    traj = trajectory({"time": 0.0, "position": [0, 0, 0], "orientation": [0, 0.7071, 0, 0.7071]})
    assert np.linalg.norm(traj.sample(0.0)[1]) == pytest.approx(1.0)


@pytest.mark.parametrize("waypoints, message", [
    ([], "at least one waypoint"),
    ([{"time": 0.0, "position": [0, 0, 0], "orientation": IDENTITY},
      {"time": 0.0, "position": [1, 0, 0], "orientation": IDENTITY}], "not after"),
    ([{"time": 1.0, "position": [0, 0, 0], "orientation": IDENTITY},
      {"time": 0.5, "position": [1, 0, 0], "orientation": IDENTITY}], "must increase strictly"),
    ([{"time": 0.0, "position": [0, 0, 0], "orientation": [0, 0, 0, 0]}], "not a unit quaternion"),
    ([{"time": 0.0, "position": [0, 0, 0], "orientation": [0, 0, 1, 1]}], "not a unit quaternion"),
    ([{"time": 0.0, "position": [0, 0, 0], "orientation": [0, 0, 1]}], "expected 4"),
    ([{"time": 0.0, "position": [0, float("nan"), 0], "orientation": IDENTITY}], "finite"),
    ([{"time": float("nan"), "position": [0, 0, 0], "orientation": IDENTITY}], "finite"),
    ([{"time": -1.0, "position": [0, 0, 0], "orientation": IDENTITY}], ">= 0"),
    ([{"time": 0.0, "position": [0, 0], "orientation": IDENTITY}], "expected 3"),
    ([{"time": 0.0, "position": ["a", 0, 0], "orientation": IDENTITY}], "expected numbers"),
    ([{"time": 0.0, "position": [0, 0, 0]}], "orientation: missing"),
    ([{"time": 0.0, "position": [0, 0, 0], "orientation": IDENTITY, "speed": 1}], "unknown keys"),
])
def test_invalid_waypoints_are_refused_with_the_offending_value(waypoints, message):
    with pytest.raises(ConfigError, match=message):
        trajectory(*waypoints)


def test_files_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"waypoints": [
        {"time": 0.0, "position": [0, 0, 0], "orientation": IDENTITY},
        {"time": 0.0, "position": [0, 0, 0], "orientation": IDENTITY}]}))
    with pytest.raises(ConfigError, match=f"{path}: waypoint 1"):
        load_trajectory(path)
    path.write_text("waypoints: [time: 1, ")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_trajectory(path)
    with pytest.raises(ConfigError, match="cannot read"):
        load_trajectory(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="multi_cartesian_constraints"):
        named_trajectory_path("no_such_trajectory")


def test_packaged_experiment_1_trajectory_crosses_both_walls_like_fig_3():
    traj = load_trajectory(named_trajectory_path("multi_cartesian_constraints"))
    times = np.linspace(0.0, traj.duration_s, 2001)
    positions = np.array([traj.sample(t)[0] for t in times])
    assert 18.0 <= traj.duration_s <= 22.0
    assert positions.min(axis=0) == pytest.approx([0.2, -0.4, 0.6])
    assert positions.max(axis=0) == pytest.approx([0.6, 0.4, 1.0])
    beyond_c1 = times[positions[:, 0] > 0.5]
    beyond_c2 = times[positions[:, 2] > 0.9]
    assert beyond_c2[0] < beyond_c1[0] < beyond_c2[-1] < beyond_c1[-1]  # C2, corner, C1
    orientations = np.array([traj.sample(t)[1] for t in times])
    assert np.ptp(orientations, axis=0) == pytest.approx(np.zeros(4))
