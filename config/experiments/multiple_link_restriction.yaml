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
  walls: [C3]
  points: [link_4, link_6, link_7]
  return_error_m: 0.01
quick_time_scale: 0.6
