# Experiment 2 of the paper, "Multiple link restriction" (Section IV-A2, Figs. 5-6).
#
# Links 4, 6 and 7 are pushed down towards C3 (z = 0.1 m) together (5.5 s at full force),
# then released; the arm must not cross C3 and must return to its goal (the flange pose
# the controller holds from the start). Only C3 acts, on link_4, link_6, link_7 and the flange.
#
# Why these numbers:
# * the constrained point of link 4 is the far end of body 4 (the A5 joint centre, offset
#   (0, -0.0105, 0.2075) m in the link_4 frame), not its origin: the link_4 origin is the
#   elbow, which cannot come below z = 0.34 - 0.4 cos(60 deg) = 0.14 m (A2's 120 deg limit),
#   so the origin could never reach C3's activation zone. Even the A5 point only reaches
#   ~6 cm above C3 while links 6 and 7 rest on the field: with the elbow at most
#   ~0.2 m high the forearm cannot put both it and the wrist within 5 cm of C3 without A2
#   entering its joint-limit field (it ends ~0.12 rad from its limit).
# * start pose: arm stretched along +y (A1 = 90 deg), A2 = 1.7 rad, forearm sloping down,
#   links 6, 7 and the flange ~6 cm above C3, link_4's point 12 cm; every point outside
#   the activation zone.
# * forces (in-process closed-loop runs, sim/closed_loop.py): 25 N on link 4 (origin) and 30 N
#   down on links 6 and 7 bring links 6/7 to 2.5-4 cm from C3 (sigma ~ 50-200), where the
#   walls' push (50 N at 25 mm) balances them; 45 N on link 4 only gains 4 mm and drives
#   A2 to 0.1 rad from its limit; 40 N from the default start pose folded the elbow over
#   and the arm did not return.
# * ramp 2 s, hold 5.5 s (the paper's red zone), ramp out 1 s, then 4.5 s to return.
number: 2
title: Multiple link restriction
duration_s: 14.0
initial_positions_rad: [1.5708, 1.7, 0.0, -0.2, 0.0, -0.3, 0.0]
trajectory: null
controller_overrides:
  points.link_4.offset_m: [0.0, -0.0105, 0.2075]
  walls.C3.points: [link_4, link_6, link_7, flange]
wrench_pushes:
  - {link: link_4, force_n: [0.0, 0.0, -25.0], start_s: 1.0, ramp_in_s: 2.0, hold_s: 5.5, ramp_out_s: 1.0}
  - {link: link_6, force_n: [0.0, 0.0, -30.0], start_s: 1.0, ramp_in_s: 2.0, hold_s: 5.5, ramp_out_s: 1.0}
  - {link: link_7, force_n: [0.0, 0.0, -30.0], start_s: 1.0, ramp_in_s: 2.0, hold_s: 5.5, ramp_out_s: 1.0}
criteria:
  max_reversals: 4
  max_wall_high_frequency_rms_m_per_s: 0.005   # 0.1 mm at 10 Hz is ~4.4 mm/s
  walls: [C3]
  points: [link_4, link_6, link_7]
  return_error_m: 0.01
  # every joint and every constrained point is judged too (README, "Oscillation criteria"):
  # velocity reversals in its field or zone, and over the whole run its velocity and its
  # commanded torque (effort_commands) above 5 Hz: 0.02 rad/s RMS is <= 0.36 mm of flange
  # vibration at 10 Hz even on A1's 0.8 m lever; 0.5 N m RMS is 1.25 % of the wrist's 40 N m
  max_joint_velocity_high_frequency_rms_rad_per_s: 0.02
  max_command_high_frequency_rms_nm: 0.5
quick_time_scale: 0.6
