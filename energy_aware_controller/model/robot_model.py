"""The arm's pinocchio model, loaded from a URDF, with chosen joints locked.

One object per robot: joint names and limits (from the URDF unless overridden by the
configuration) and frame look-ups that fail with the name that was not found.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pinocchio as pin

from ..errors import ConfigError


@dataclass(frozen=True)
class JointLimits:
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    velocity_rad_per_s: np.ndarray
    effort_nm: np.ndarray


class RobotModel:
    """pinocchio model of a serial arm with only revolute/prismatic 1-dof joints."""

    def __init__(self, model: pin.Model, urdf_path: Path):
        for joint_id in range(1, model.njoints):
            if model.joints[joint_id].nq != 1 or model.joints[joint_id].nv != 1:
                raise ConfigError(
                    f"joint {model.names[joint_id]!r} has nq={model.joints[joint_id].nq}: only "
                    "1-dof joints are supported (lock the others with locked_joints)")
        self.model = model
        self.urdf_path = Path(urdf_path)
        self.joint_names: tuple[str, ...] = tuple(model.names[i] for i in range(1, model.njoints))
        self.limits = JointLimits(
            lower_rad=np.array(model.lowerPositionLimit, dtype=float),
            upper_rad=np.array(model.upperPositionLimit, dtype=float),
            velocity_rad_per_s=np.array(model.velocityLimit, dtype=float),
            effort_nm=np.array(model.effortLimit, dtype=float),
        )

    @classmethod
    def from_urdf(cls, urdf_path: str | Path,
                  locked_joints: Mapping[str, float] | None = None) -> "RobotModel":
        """Load ``urdf_path``; joints in ``locked_joints`` are fixed at the given position.

        Raises:
            ConfigError: the file cannot be parsed, or a locked joint is unknown.
        """
        path = Path(urdf_path)
        if not path.is_file():
            raise ConfigError(f"robot description file not found: {str(urdf_path)!r}")
        try:
            full = pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # pinocchio raises plain RuntimeError / ValueError
            raise ConfigError(f"cannot load URDF {str(path)!r}: {exc}") from exc
        locked_joints = dict(locked_joints or {})
        if not locked_joints:
            return cls(full, path)
        q_ref = pin.neutral(full)
        ids = []
        for name, value in locked_joints.items():
            if not full.existJointName(name):
                raise ConfigError(f"locked joint {name!r} is not a joint of {path.name}")
            joint_id = full.getJointId(name)
            if not np.isfinite(value):
                raise ConfigError(f"locked joint {name!r} position must be finite, got {value!r}")
            q_ref[full.joints[joint_id].idx_q] = float(value)
            ids.append(joint_id)
        return cls(pin.buildReducedModel(full, ids, q_ref), path)

    def with_payload(self, frame_name: str, mass_kg: float, com_in_frame_m) -> "RobotModel":
        """A copy carrying a point-mass tool payload at ``com_in_frame_m`` in ``frame_name``.

        The mass is added to the inertia of the joint that moves the frame, so M(q),
        C(q, q̇) and g(q) include it.

        Raises:
            ConfigError: negative/non-finite mass, bad centre of mass, unknown frame.
        """
        com = np.asarray(com_in_frame_m, dtype=float)
        if not (np.isfinite(mass_kg) and mass_kg >= 0.0):
            raise ConfigError(f"payload mass must be finite and >= 0 kg, got {mass_kg!r}")
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ConfigError(f"payload centre of mass must be 3 finite numbers (m), got {com_in_frame_m!r}")
        model = self.model.copy()
        if mass_kg > 0.0:
            frame = model.frames[self.frame_id(frame_name)]
            point = frame.placement.act(com)
            model.inertias[frame.parentJoint] += pin.Inertia(mass_kg, point, np.zeros((3, 3)))
        return RobotModel(model, self.urdf_path)

    def with_rotor_inertia(self, inertia_kgm2) -> "RobotModel":
        """A copy whose joints carry the reflected rotor inertia ``inertia_kgm2`` (1 value
        for all or one per joint, kg m² at the link side): pinocchio's armature, added to
        the diagonal of M(q); C(q, q̇) q̇ and g(q) are unchanged.

        Raises:
            ConfigError: wrong count, negative or non-finite values.
        """
        values = np.asarray(inertia_kgm2, dtype=float).ravel()
        if values.size == 1:
            values = np.full(self.model.nv, float(values[0]))
        if values.shape != (self.model.nv,) or not np.all(np.isfinite(values)) or np.any(values < 0.0):
            raise ConfigError(f"rotor inertia needs 1 or {self.model.nv} finite values >= 0 kg m^2, "
                              f"got {np.asarray(inertia_kgm2).tolist()!r}")
        model = self.model.copy()
        model.armature = values
        return RobotModel(model, self.urdf_path)

    @property
    def nq(self) -> int:
        return self.model.nq

    def frame_id(self, name: str) -> int:
        """pinocchio frame id of a link/frame name. Raises ConfigError when unknown."""
        if not self.model.existFrame(name):
            links = sorted({f.name for f in self.model.frames if f.type == pin.FrameType.BODY})
            raise ConfigError(f"unknown link/frame {name!r}; the model has links {links}")
        return self.model.getFrameId(name)

    def gravity_torque_nm(self, q_rad: np.ndarray) -> np.ndarray:
        """g(q): the joint torques that hold the arm against gravity (eq. 1)."""
        data = self.model.createData()
        return np.array(pin.computeGeneralizedGravity(self.model, data, np.asarray(q_rad, float)))
