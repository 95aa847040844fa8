"""energy_aware_controller: energy-aware impedance control with virtual walls (IROS 2020).

The control law lives in :mod:`energy_aware_controller.control` (numpy + pinocchio, no ROS).
"""
