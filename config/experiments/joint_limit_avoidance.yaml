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
quick_time_scale: 0.6
