"""A torque-driven simulation of the arm around MuJoCo's MjModel / MjData (no ROS).

Shared by the ``sim`` node (the plant of the experiment runner, which launches it),
the in-process closed loop (:mod:`.closed_loop`: the safety Monte Carlo, the demo), the
FRI robot emulator and the experiments' video renderer. One :class:`Simulation` owns
one ``MjData``; every quantity it takes or returns is ordered like its ``joint_names``
(by default the actuated joints in model order).

What a step does, in order:

1. the commanded joint torques are clamped to the actuators' ``ctrlrange`` (the
   data-sheet torques); which joints were clamped is reported;
2. external loads are added: joint torques (``qfrc_applied``) and, per body, a
   wrench given in the world frame *at the body origin* (the link frame);
3. MuJoCo integrates one ``timestep`` — unless the brake is engaged, see below.

External wrench convention: MuJoCo's ``xfrc_applied`` acts at the body's centre of
mass, so a wrench ``(f, m_o)`` about the body origin ``o`` is applied as
``(f, m_o + (o - c) x f)`` with ``c`` the COM, recomputed every step from the current
kinematics (``mj_step1`` / ``mj_step2`` split, so the moment arm is never one step old).

:meth:`Simulation.step_finite` and :meth:`Simulation.set_state_finite` skip the input
checks of :meth:`Simulation.step` and :meth:`Simulation.set_state`, for callers that
compute valid inputs themselves every step (the checks cost a good share of a step).

Brake: what an arm does when its commands stop — the brakes engage and the joints
hold the position they had when the brake was engaged. Modelled as a kinematic hold
(q fixed, q̇ = 0, time advances); the applied torque reported while braked is the
torque the brakes exert to hold the arm against gravity and the external loads.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from ..errors import ConfigError, InputError
from .mujoco_plant import PlantOptions, build_plant


@dataclass(frozen=True)
class StepReport:
    """What happened in one :meth:`Simulation.step`."""

    clamped: np.ndarray
    """bool per joint: the command exceeded the torque limit and was clamped."""
    braked: bool
    time_s: float

    @property
    def any_clamped(self) -> bool:
        return bool(self.clamped.any())


def _finite_vector(name: str, value, length: int) -> np.ndarray:
    """``value`` as a float vector of ``length`` finite entries, else InputError."""
    try:
        vector = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be {length} numbers, got {value!r}") from exc
    if vector.shape != (length,):
        raise InputError(f"{name} must have {length} values, got {vector.size}: {value!r}")
    if not np.all(np.isfinite(vector)):
        bad = [i for i in range(length) if not np.isfinite(vector[i])]
        raise InputError(f"{name} must be finite, got {vector.tolist()!r} (entries {bad})")
    return vector


def _index(addresses: np.ndarray) -> slice | np.ndarray:
    """``addresses`` as a slice when they are consecutive and ascending (the usual case:
    a slice reads and writes MuJoCo's arrays several times faster), else unchanged."""
    first = int(addresses[0])
    if np.array_equal(addresses, np.arange(first, first + addresses.size)):
        return slice(first, first + addresses.size)
    return addresses


class Simulation:
    """The simulated arm: reset, step with torques, external loads, brake, read state."""

    def __init__(self, model: mujoco.MjModel, joint_names: Sequence[str] | None = None):
        self.model = model
        self.data = mujoco.MjData(model)
        actuated = self._actuated_joints(model)
        if joint_names is None or len(joint_names) == 0:
            joint_names = list(actuated)
        joint_names = [str(name) for name in joint_names]
        if len(set(joint_names)) != len(joint_names):
            raise ConfigError(f"joint_names has duplicates: {joint_names!r}")
        unknown = [name for name in joint_names if name not in actuated]
        if unknown:
            raise ConfigError(
                f"joint_names {unknown!r} are not actuated joints of the model; "
                f"it has {list(actuated)!r}")
        missing = [name for name in actuated if name not in joint_names]
        if missing:
            raise ConfigError(f"joint_names must list every actuated joint; missing {missing!r}")
        self.joint_names: tuple[str, ...] = tuple(joint_names)
        self.n_joints = len(joint_names)
        joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names]
        self._qpos_adr = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self._dof_adr = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self._actuator_id = np.array([actuated[n] for n in joint_names])
        # the same addresses, for indexing MuJoCo's arrays
        self._qpos_index = _index(self._qpos_adr)
        self._dof_index = _index(self._dof_adr)
        self._actuator_index = _index(self._actuator_id)
        ctrl_range = model.actuator_ctrlrange[self._actuator_id]
        limited = model.actuator_ctrllimited[self._actuator_id].astype(bool)
        self.torque_lower_nm = np.where(limited, ctrl_range[:, 0], -np.inf)
        self.torque_upper_nm = np.where(limited, ctrl_range[:, 1], np.inf)
        self.body_names: tuple[str, ...] = tuple(model.body(i).name for i in range(model.nbody))
        # per body: (force_world_n, torque_world_at_origin_nm)
        self._wrenches: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._joint_torque_ext_nm = np.zeros(self.n_joints)
        self._applied_torque_nm = np.zeros(self.n_joints)
        self._braked = False
        self._q_hold_rad = np.zeros(self.n_joints)
        self._kinematics_stale = True
        self.reset()

    @classmethod
    def from_urdf(cls, urdf_path: str | Path, options: PlantOptions | None = None,
                  joint_names: Sequence[str] | None = None) -> "Simulation":
        """Build the plant (:func:`mujoco_plant.build_plant`; ``options`` default
        :class:`~.mujoco_plant.PlantOptions`) and wrap it."""
        options = PlantOptions() if options is None else options
        try:
            model = build_plant(urdf_path, options)
        except ValueError as exc:
            raise ConfigError(f"cannot build the plant from {str(urdf_path)!r}: {exc}") from exc
        return cls(model, joint_names)

    @staticmethod
    def _actuated_joints(model: mujoco.MjModel) -> dict[str, int]:
        """Joint name -> actuator id, for 1-dof joints driven by a joint actuator."""
        actuated: dict[str, int] = {}
        for actuator_id in range(model.nu):
            if int(model.actuator_trntype[actuator_id]) != int(mujoco.mjtTrn.mjTRN_JOINT):
                continue
            joint_id = model.actuator_trnid[actuator_id, 0]
            if int(model.jnt_type[joint_id]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                actuated[model.joint(joint_id).name] = actuator_id
        if not actuated:
            raise ConfigError("the model has no joint actuators")
        return actuated

    # ------------------------------------------------------------------ state
    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def q_rad(self) -> np.ndarray:
        return self.data.qpos[self._qpos_index].copy()

    @property
    def qd_rad_per_s(self) -> np.ndarray:
        return self.data.qvel[self._dof_index].copy()

    @property
    def applied_torque_nm(self) -> np.ndarray:
        """Motor torque of the last step; while braked, the torque the brakes hold."""
        return self._applied_torque_nm.copy()

    @property
    def braked(self) -> bool:
        return self._braked

    def body_id(self, name: str) -> int:
        """MuJoCo body id of a link name. Raises InputError when unknown."""
        body_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, str(name))
        if body_id < 0:
            raise InputError(f"unknown body {name!r}; the model has bodies {list(self.body_names)!r}")
        return body_id

    def _fresh_kinematics(self) -> None:
        if self._kinematics_stale:
            mujoco.mj_kinematics(self.model, self.data)
            self._kinematics_stale = False

    def body_position_m(self, name: str) -> np.ndarray:
        """Origin of body ``name`` in the world frame, at the current q."""
        body_id = self.body_id(name)
        self._fresh_kinematics()
        return self.data.xpos[body_id].copy()

    # ------------------------------------------------------------------ set-up
    def reset(self, q_rad: Sequence[float] | None = None,
              qd_rad_per_s: Sequence[float] | None = None) -> None:
        """Back to time 0 at ``q_rad`` (default: all zero) and ``qd`` (default zero).

        External loads are cleared and the brake released.

        Raises:
            InputError: wrong length or non-finite values.
        """
        q = np.zeros(self.n_joints) if q_rad is None else _finite_vector("q_rad", q_rad, self.n_joints)
        qd = (np.zeros(self.n_joints) if qd_rad_per_s is None
              else _finite_vector("qd_rad_per_s", qd_rad_per_s, self.n_joints))
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qpos_index] = q
        self.data.qvel[self._dof_index] = qd
        self._wrenches.clear()
        self._joint_torque_ext_nm[:] = 0.0
        self._applied_torque_nm[:] = 0.0
        self._braked = False
        mujoco.mj_forward(self.model, self.data)
        self._kinematics_stale = False

    def set_state(self, q_rad: Sequence[float], qd_rad_per_s: Sequence[float]) -> None:
        """Put the arm at ``q_rad`` moving with ``qd_rad_per_s``, without integrating.

        Sets the state directly and recomputes what depends on it (``mj_forward``), for
        a caller that prescribes the motion (e.g. an ideal position controller). Time,
        external loads and the brake are unchanged; while braked, the brake holds the
        new ``q_rad`` from the next step on.

        Raises:
            InputError: wrong length or non-finite values (the state is unchanged).
        """
        self.set_state_finite(_finite_vector("q_rad", q_rad, self.n_joints),
                              _finite_vector("qd_rad_per_s", qd_rad_per_s, self.n_joints))

    def set_state_finite(self, q_rad: np.ndarray, qd_rad_per_s: np.ndarray) -> None:
        """:meth:`set_state` for a state the caller guarantees to be valid: float64 arrays
        of ``n_joints`` finite values, not checked here (for callers that set the state
        every step from values they checked themselves)."""
        self.data.qpos[self._qpos_index] = q_rad
        self.data.qvel[self._dof_index] = qd_rad_per_s
        if self._braked:
            self._q_hold_rad = np.array(q_rad, dtype=float)
        mujoco.mj_forward(self.model, self.data)
        self._kinematics_stale = False

    def set_external_wrench(self, body: str, force_world_n: Sequence[float],
                            torque_world_nm: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Apply a wrench to ``body`` until replaced; an all-zero wrench clears it.

        ``force_world_n`` and ``torque_world_nm`` are in the world frame; the torque is
        about the body origin (link frame), not its COM.

        Raises:
            InputError: unknown body, wrong lengths or non-finite values.
        """
        body_id = self.body_id(body)
        if body_id == 0:
            raise InputError(f"body {body!r} is the world and cannot be pushed")
        force = _finite_vector(f"force on {body!r}", force_world_n, 3)
        torque = _finite_vector(f"torque on {body!r}", torque_world_nm, 3)
        if not force.any() and not torque.any():
            self._wrenches.pop(body_id, None)
            self.data.xfrc_applied[body_id] = 0.0
        else:
            self._wrenches[body_id] = (force, torque)

    def set_external_joint_torques(self, torque_nm: Sequence[float]) -> None:
        """Add ``torque_nm`` (one per joint) to every following step until replaced.

        Raises:
            InputError: wrong length or non-finite values.
        """
        self._joint_torque_ext_nm = _finite_vector("external joint torques", torque_nm, self.n_joints)

    @property
    def external_wrench_bodies(self) -> tuple[str, ...]:
        """Names of the bodies that carry an external wrench now."""
        return tuple(self.body_names[body_id] for body_id in self._wrenches)

    @property
    def external_joint_torques_nm(self) -> np.ndarray:
        return self._joint_torque_ext_nm.copy()

    def engage_brake(self) -> None:
        """Hold the current position (q̇ = 0) until :meth:`release_brake`."""
        if not self._braked:
            self._braked = True
            self._q_hold_rad = self.q_rad.copy()
            self.data.qvel[:] = 0.0

    def release_brake(self) -> None:
        """Let the arm move again, from rest at the held position."""
        self._braked = False

    # ------------------------------------------------------------------ stepping
    def clamp(self, torque_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(clamped torque, bool mask of clamped joints) for a finite torque vector."""
        # np.clip costs several times more than this on 7 values
        clamped_torque = np.minimum(np.maximum(torque_nm, self.torque_lower_nm), self.torque_upper_nm)
        return clamped_torque, clamped_torque != torque_nm

    def step(self, torque_nm: Sequence[float] | None = None) -> StepReport:
        """Advance one timestep with the commanded joint torques (default zero).

        Raises:
            InputError: wrong length or non-finite values (nothing is stepped).
        """
        if torque_nm is None:
            command = np.zeros(self.n_joints)
        else:
            command = _finite_vector("torque command", torque_nm, self.n_joints)
        return self.step_finite(command)

    def step_finite(self, torque_nm: np.ndarray) -> StepReport:
        """:meth:`step` for a torque the caller guarantees to be valid: a float64 array of
        ``n_joints`` finite values, not checked here (for loops that compute the torque
        themselves every step; a non-finite value reaches MuJoCo unchecked)."""
        command, clamped = self.clamp(torque_nm)
        model, data = self.model, self.data
        if self._braked:
            data.ctrl[:] = 0.0
            data.qpos[self._qpos_index] = self._q_hold_rad
            data.qvel[:] = 0.0
            data.qfrc_applied[self._dof_index] = self._joint_torque_ext_nm
            mujoco.mj_kinematics(model, data)
            self._apply_wrenches()
            mujoco.mj_forward(model, data)
            # the brakes cancel whatever would accelerate the arm from rest
            self._applied_torque_nm = -data.qfrc_smooth[self._dof_index]
            data.qacc[:] = 0.0
            data.time += model.opt.timestep
            self._kinematics_stale = False
            return StepReport(clamped, True, float(data.time))
        data.ctrl[self._actuator_index] = command
        data.qfrc_applied[self._dof_index] = self._joint_torque_ext_nm
        mujoco.mj_step1(model, data)
        self._apply_wrenches()
        mujoco.mj_step2(model, data)
        self._applied_torque_nm = data.qfrc_actuator[self._dof_index].copy()
        self._kinematics_stale = True
        return StepReport(clamped, False, float(data.time))

    def _apply_wrenches(self) -> None:
        """xfrc_applied from the stored origin wrenches with the current COM offsets."""
        data = self.data
        for body_id, (force, torque_at_origin) in self._wrenches.items():
            rx, ry, rz = data.xpos[body_id] - data.xipos[body_id]
            fx, fy, fz = force
            data.xfrc_applied[body_id, :3] = force
            data.xfrc_applied[body_id, 3:] = torque_at_origin + (
                ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)
