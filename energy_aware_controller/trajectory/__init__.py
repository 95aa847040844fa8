"""Desired-pose trajectories: waypoints loaded from YAML, sampled at any time (ROS-free)."""
from energy_aware_controller.trajectory.pose_trajectory import (
    PoseTrajectory, Waypoint, load_trajectory, named_trajectory_path, slerp)

__all__ = ["PoseTrajectory", "Waypoint", "load_trajectory", "named_trajectory_path", "slerp"]
