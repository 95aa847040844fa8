"""What the controller node publishes on ``~/constraints`` each tick (ROS-free): labels and values.

Per point: the distance to its nearest wall (m) and the wall field's σ (eq. 19),
summed over the walls acting on it; per joint: the joint-limit torque τ_JLA (eq. 23)
and the walls' torque τ_CC (eqs. 21–22), N m. The labels name each entry
(``distance:<point>``, ``sigma:<point>``, ``tau_jla:<joint>``, ``tau_cc:<joint>``), in
the order of the values.
"""
from __future__ import annotations

import numpy as np

from ..controller import ControllerTick, EnergyAwareController


def constraint_labels(controller: EnergyAwareController) -> tuple[str, ...]:
    """The label of each entry of :func:`constraint_values`."""
    points = [p.name for p in controller.points]
    return (tuple(f"distance:{p}" for p in points) + tuple(f"sigma:{p}" for p in points)
            + tuple(f"tau_jla:{j}" for j in controller.joint_names)
            + tuple(f"tau_cc:{j}" for j in controller.joint_names))


def constraint_values(controller: EnergyAwareController, tick: ControllerTick) -> np.ndarray:
    """The point distances (m), the σ of each point summed over its wall contacts, τ_JLA
    and τ_CC (N m) of ``tick``, one array in the order of :func:`constraint_labels`."""
    sigma = np.zeros(len(controller.points))
    if tick.wall_contacts:
        names = [p.name for p in controller.points]
        for contact in tick.wall_contacts:
            sigma[names.index(contact.point)] += contact.sigma
    return np.concatenate((tick.point_distances_m, sigma, tick.joint_limit_torque_nm, tick.wall_torque_nm))
