"""MuJoCo plant of the arm (ROS-free)."""
