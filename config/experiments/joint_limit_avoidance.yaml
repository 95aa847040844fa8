# Experiment 3 of the paper, "Joint limit avoidance" (Section IV-B, Fig. 7).
#
# Joints A2, A4 and A6 are pushed towards their limits (A2, A6 upper +120 deg, A4 lower
# -120 deg) by external joint torques; the walls are off (the paper's joint-limit test has
# none). The spring first resists, then, as the arm creeps through its redundancy, the
# stored energy passes E_max, lambda drops (compliant arm) and the joints run into their
# limit fields, which stop them ~0.08-0.10 rad from the limits (tau_JLA 11-29 N m).
#
# Why these numbers (in-process closed-loop runs, sim/closed_loop.py):
# * start 0.34-0.39 rad from each limit (outside the 0.2 rad field), so the joints need
#   to travel little once the spring gives way;
# * torques 30 / -28 / 10 N m: the joint-limit field balances a torque tau at distance
#   q with 0.025/q^2 (1/q - 5) = tau, i.e. ~0.08 rad for 30 N m and ~0.1 rad for 12 N m;
#   -20 N m on A4 never got it into its field, -45 N m (and 25-35 N m from a pose 1.3 rad
#   from the A2 limit) made the unpushed joints swing wildly once lambda -> 0 and A2/A4
#   went past their limits, the field being capped by the torque limits.
# * ramp 3 s, hold 7 s (the paper's ~7 s), ramp out 1.5 s, 5.5 s to settle.
number: 3
title: Joint limit avoidance
duration_s: 17.0
initial_positions_rad: [0.0, 1.7, 0.0, -1.75, 0.0, 1.75, 0.0]
trajectory: null
controller_overrides:
  walls.C1.enabled: false
  walls.C2.enabled: false
  walls.C3.enabled: false
joint_pushes:
  - {torque_nm: [0.0, 30.0, 0.0, -28.0, 0.0, 10.0, 0.0], start_s: 1.0, ramp_in_s: 3.0, hold_s: 7.0, ramp_out_s: 1.5}
criteria:
  joints: [A2, A4, A6]
  require_compliance: true
  # every joint and every constrained point is judged too (README, "Oscillation criteria"):
  # velocity reversals in its field or zone, and over the whole run its velocity and its
  # commanded torque (effort_commands) above 5 Hz: 0.02 rad/s RMS is <= 0.36 mm of flange
  # vibration at 10 Hz even on A1's 0.8 m lever; 0.5 N m RMS is 1.25 % of the wrist's 40 N m
  max_joint_velocity_high_frequency_rms_rad_per_s: 0.02
  max_command_high_frequency_rms_nm: 0.5
  # the spring's give-way (lambda < 1 until 0.5 s after lambda < 0.5) is left out of the 5 Hz
  # measures: past E_max the spring's pull falls as 2 E_max / dx, the arm snaps through into the
  # limit fields and they stop it, one deceleration of ~0.1 s that is all above 5 Hz (with one
  # tick of loop delay A2 comes in at ~1.7 rad/s). The reversals still count over the whole run.
  give_way_excluded_s: 0.5
# --quick keeps the full timing: the spring gives way only after ~4 s of full push (the
# arm creeps through the redundancy until E_max is exceeded), a shorter hold never gets there
quick_time_scale: 1.0
