# Experiment 1 of the paper, "Multi Cartesian constraints" (Section IV-A1, Figs. 2-4).
#
# The flange follows the ~20 s goal trajectory config/trajectories/multi_cartesian_constraints.yaml
# (played by the trajectory node), whose goal lies beyond C2 (z = 0.9 m) from 2.6 s to 7.3 s
# and beyond C1 (x = 0.5 m) from 5.4 s to 14.0 s. As in the paper only the flange
# (frame 7, the end effector) is constrained, by C1 and C2; C3 is off.
#
# Pass (docs/design.md §3): the flange never crosses C1 or C2, no oscillation along or between
# the walls, the stored energy T + lambda U never exceeds E_max.
number: 1
title: Multi Cartesian constraints
duration_s: 21.0
# The flange exactly at the first waypoint (0.20, -0.40, 0.60) m with the trajectory's
# orientation (tool z along world +x), found by inverse kinematics (pinocchio, damped
# least squares). The arm holds this pose until the first goal arrives, so the first goal
# is no jump. A4 = -1.846 rad is forced by the wrist-to-shoulder distance (0.48 m) and is
# 0.25 rad from its limit, just outside the joint-limit field.
initial_positions_rad: [-1.307, 0.079, -0.086, -1.846, 1.640, 1.406, -1.930]
trajectory: multi_cartesian_constraints
controller_overrides:
  walls.C1.points: [flange]
  walls.C2.points: [flange]
  walls.C3.enabled: false
criteria:
  walls: [C1, C2]
  points: [flange]
  max_reversals: 4
  max_wall_high_frequency_rms_m_per_s: 0.005   # 0.1 mm at 10 Hz is ~4.4 mm/s
  # every joint and every constrained point is judged too (README, "Oscillation criteria"):
  # velocity reversals in its field or zone, and over the whole run its velocity and its
  # commanded torque (effort_commands) above 5 Hz: 0.02 rad/s RMS is <= 0.36 mm of flange
  # vibration at 10 Hz even on A1's 0.8 m lever; 0.5 N m RMS is 1.25 % of the wrist's 40 N m
  max_joint_velocity_high_frequency_rms_rad_per_s: 0.02
  max_command_high_frequency_rms_nm: 0.5
# --quick: every time x 0.6 (12.6 s; the goal moves 1.7x faster)
quick_time_scale: 0.6
