"""The KUKA LBR iiwa 7 R800's joint names and the package's start poses, defined once.

Plain constants (no numpy, no model): the controller's schema, the sim, the FRI bridge
and robot emulator, the experiments and the tests all take them from here.
"""
from __future__ import annotations

IIWA7_JOINT_NAMES: tuple[str, ...] = ("A1", "A2", "A3", "A4", "A5", "A6", "A7")
"""The packaged URDF's actuated joints, base to flange (FRI's order A1..A7)."""

IIWA7_START_POSE_RAD: tuple[float, ...] = (0.0, 0.1, 0.0, -1.5, 0.0, 1.7, 0.0)
"""Default start pose of the iiwa 7: flange at about (0.42, 0, 0.60) m, its z axis
tilted 9 deg from straight down, elbow bent 1.5 rad, shoulder A2 off zero (A1 and A3
not aligned), wrist A6 0.39 rad from its limit (outside the 0.2 rad joint-limit
field): away from singularities (smallest flange Jacobian singular value ~0.2). Every
link origin is inside the paper's walls (x < 0.45, 0.1 < z < 0.9), so every
experiment can start from it."""

IIWA7_FRI_EMULATOR_START_POSE_RAD: tuple[float, ...] = (0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0)
"""Default start pose of the FRI robot emulator (``fri/emulator/``, the
``fri_robot`` node): shoulder and elbow bent, wrist A6 0.9 rad."""
