"""The MuJoCo plant built from the same URDF that pinocchio loads.

MuJoCo reads the URDF directly (``mujoco.MjSpec.from_file``); before compiling we
add what a torque-controlled real arm has and the URDF does not describe:

* one torque motor per joint, ``ctrlrange`` = the URDF (data-sheet) effort limit;
* viscous joint damping ``joint_damping_nms_per_rad`` (default 0.2 N m s/rad) and
  reflected rotor inertia ``armature_kgm2`` (default 0.01 kg m^2) on every joint,
  modest values standing in for the drive-train effects no public source
  quantifies (docs/robot_description.md); the controller's pinocchio model deliberately does not
  know them;
* no contacts (the walls are virtual, self-collision is not modelled);
* the fixed flange body ``link_ee`` is kept (``fusestatic`` off) so the flange
  frame exists in both models;
* an optional tool payload (point mass at an offset in the flange frame).

Dynamics: ``implicitfast`` integrator, 1 ms step by default.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np


@dataclass(frozen=True)
class PlantOptions:
    """What the simulator adds to the URDF (see module docstring)."""

    timestep_s: float = 0.001
    joint_damping_nms_per_rad: float = 0.2
    armature_kgm2: float = 0.01
    payload_mass_kg: float = 0.0
    payload_com_in_flange_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    flange_body: str = "link_ee"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.timestep_s) and 0.0 < self.timestep_s <= 0.01):
            raise ValueError(f"timestep_s must be in (0, 0.01] s, got {self.timestep_s!r}")
        for name in ("joint_damping_nms_per_rad", "armature_kgm2", "payload_mass_kg"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        com = np.asarray(self.payload_com_in_flange_m, dtype=float)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ValueError(f"payload_com_in_flange_m must be 3 finite numbers, got {self.payload_com_in_flange_m!r}")


def build_spec(urdf_path: str | Path, options: PlantOptions = PlantOptions()) -> mujoco.MjSpec:
    """The MjSpec of the plant, before compiling (for callers that add more)."""
    spec = mujoco.MjSpec.from_file(str(urdf_path))
    spec.compiler.fusestatic = False
    spec.compiler.discardvisual = True
    spec.option.timestep = options.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    for joint in spec.joints:
        if joint.type not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            continue
        joint.damping = np.full(np.shape(joint.damping), options.joint_damping_nms_per_rad)
        joint.armature = options.armature_kgm2
        # effort limit from the URDF becomes the actuator range; URDF import stores it
        # as the joint's actuatorfrcrange
        effort = float(joint.actfrcrange[1]) if joint.actfrclimited else 0.0
        actuator = spec.add_actuator()
        actuator.name = joint.name
        actuator.target = joint.name
        actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
        actuator.gainprm[0] = 1.0
        if effort > 0.0:
            actuator.ctrllimited = True
            actuator.ctrlrange = [-effort, effort]
    if options.payload_mass_kg > 0.0:
        flange = spec.body(options.flange_body)
        if flange is None:
            raise ValueError(f"flange body {options.flange_body!r} not in the model")
        payload = flange.add_body()
        payload.name = "payload"
        payload.pos = list(options.payload_com_in_flange_m)
        payload.ipos = [0.0, 0.0, 0.0]  # MjSpec's default (NaN) compiles to ipos = pos: COM at twice the offset
        payload.mass = options.payload_mass_kg
        inertia = max(options.payload_mass_kg * 1e-4, 1e-8)
        payload.inertia = [inertia, inertia, inertia]
        payload.explicitinertial = True
    return spec


def build_plant(urdf_path: str | Path, options: PlantOptions = PlantOptions()) -> mujoco.MjModel:
    """Compile the plant of the arm in ``urdf_path`` (see module docstring)."""
    return build_spec(urdf_path, options).compile()
