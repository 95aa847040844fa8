"""The pushes a node takes for the simulated plant (ROS-free): body wrenches and joint
torques, checked when they arrive and queued for their stamps
(:class:`.input_schedule.InputSchedule` of the plant's :class:`.plant_stepper.PlantStepper`).

A wrench names a body of the model other than the world; force and torque are in the
world frame, the torque about the body origin. Joint torques have one value per joint.
Values must be finite. A stamp of 0 means "from the next step". Anything else raises
:class:`..errors.InputError` naming the bad value, and nothing is queued.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .plant_stepper import PlantStepper


class ExternalInputs:
    """Checks and queues the external inputs of ``plant`` (see the module docstring)."""

    def __init__(self, plant: PlantStepper):
        self.plant = plant
        self.sim = plant.sim

    def push_wrench(self, body: str, force_world_n: tuple, torque_world_nm: tuple, stamp_ns: int) -> None:
        """Queue a wrench on ``body`` from sim time ``stamp_ns``."""
        if not body:
            raise InputError("header.frame_id is empty: it must name the body to push")
        if self.sim.body_id(body) == 0:
            raise InputError(f"body {body!r} is the world and cannot be pushed")
        if not np.all(np.isfinite(force_world_n + torque_world_nm)):
            raise InputError(f"force {force_world_n} and torque {torque_world_nm} on {body!r} must be finite")
        self._schedule(stamp_ns, "wrench", body, force_world_n + torque_world_nm)

    def checked_joint_torques(self, data) -> np.ndarray:
        """``data`` as joint torques (N m), one finite value per joint."""
        values = np.asarray(data, dtype=float)
        n = self.sim.n_joints
        if values.shape != (n,):
            raise InputError(f"external joint torques must have {n} values, got {values.size}: {list(data)!r}")
        if not np.all(np.isfinite(values)):
            raise InputError(f"external joint torques must be finite, got {values.tolist()!r}")
        return values

    def push_joint_torques(self, torque_nm: np.ndarray, stamp_ns: int) -> None:
        """Queue joint torques checked by :meth:`checked_joint_torques` from sim time ``stamp_ns``."""
        self._schedule(stamp_ns, "joint_torques", values=torque_nm)

    def _schedule(self, stamp_ns: int, kind: str, body: str = "", values=()) -> None:
        inputs = self.plant.inputs
        if not inputs.add(self.plant.time_ns, stamp_ns, kind, body, values):
            raise InputError(f"{len(inputs)} inputs already wait for their stamps (stamped far ahead?)")
