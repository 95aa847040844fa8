# Experiment 1 of the paper ("Multi Cartesian constraints", Figs. 2-3): a ~20 s flange
# trajectory that runs through the virtual walls C1 (x = 0.5 m) and C2 (z = 0.9 m).
# The goal goes through the walls; the walls stop the real arm.
#
# With linear interpolation between these waypoints the goal is beyond C2 (z > 0.9) from
# t = 2.6 s to 7.3 s and beyond C1 (x > 0.5) from t = 5.4 s to 14.0 s, so the flange runs
# along C2, into the corner between both walls and along C1, as in Fig. 3.
# Ranges as in Fig. 3: x 0.2 -> 0.6 m, y -0.4 -> 0.4 m, z 0.6 -> 1.0 m (base frame link_0).
#
# Orientation, constant: tool z axis along world +x (flange facing C1), i.e. a +90 deg
# rotation about the base y axis. Not "flange pointing down": with the flange down, the
# wrist point (0.126 m above the flange) at the corner x = 0.5, z = 0.9 would be 0.85 m
# from the shoulder (joint 2 axis, z = 0.34 m), beyond the iiwa 7's 0.8 m between the
# joint 2 and joint 6 axes; facing +x it stays within 0.68 m everywhere the walls allow.
description: Multi Cartesian constraints (paper Fig. 3), through C1 (x = 0.5) and C2 (z = 0.9)
orientation: [0.0, 0.7071068, 0.0, 0.7071068]
waypoints:
  - {time: 0.0, position: [0.20, -0.40, 0.60]}
  - {time: 3.0, position: [0.30, -0.25, 0.95]}
  - {time: 6.0, position: [0.55, 0.00, 1.00]}
  - {time: 8.0, position: [0.60, 0.10, 0.85]}
  - {time: 12.0, position: [0.60, 0.30, 0.70]}
  - {time: 15.0, position: [0.45, 0.40, 0.65]}
  - {time: 20.0, position: [0.30, 0.40, 0.60]}
