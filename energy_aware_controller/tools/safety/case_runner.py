"""One Monte Carlo case run: the controller's ControlLoop closed in-process around the MuJoCo arm,
the goal and the shove applied, every tick recorded for the metrics."""
from __future__ import annotations

import math
from dataclasses import asdict, replace

import numpy as np

import mujoco

from ...config.controller_config import load_controller_config, parameter_specs
from ...control.control_loop import ControlLoop
from ...control.controller import EnergyAwareController
from ...errors import ConfigError, InputError
from ...model.iiwa7 import IIWA7_START_POSE_RAD
from ...control.saturation import saturate_torque_nm
from ...description import iiwa7_urdf_path, resolve_urdf
from ...sim.closed_loop import ClosedLoop
from ...sim.encoder_model import EncoderModel
from ...sim.plant_stepper import PlantStepper
from ...sim.simulation import Simulation
from .case_metrics import case_metrics, joint_metrics
from .case_sampling import Case, make_case
from .resistibility import resistibility_metrics, shove_holding_torque_nm
from .run_settings import RunSettings
from .shaping_variants import WholeSumRateLimit

LOOP_DELAY_PARAMETER = "loop_delay_ticks"


def controller_knows_loop_delay() -> bool:
    """Whether the controller's parameter schema has ``loop_delay_ticks`` (the delay its
    velocity-feedback caps are designed for)."""
    return any(spec.name == LOOP_DELAY_PARAMETER for spec in parameter_specs())


class CaseRunner:
    """Owns one controller and one simulation; runs cases one after the other."""

    def __init__(self, settings: RunSettings):
        self.settings = settings
        overrides = {}
        if settings.torque_rate_limit_nm_per_s is not None:
            overrides["torque_rate_limit_nm_per_s"] = settings.torque_rate_limit_nm_per_s
        self.controller_knows_delay = controller_knows_loop_delay()
        if self.controller_knows_delay:
            overrides[LOOP_DELAY_PARAMETER] = settings.told_delay_ticks
        overrides.update(settings.controller_overrides)
        config = load_controller_config(settings.resolved_config(), overrides=overrides)
        self.controller = EnergyAwareController(config, urdf_path=resolve_urdf(config.robot_description_file))
        self.rate_limit_nm_per_s = self.controller.config.torque_rate_limit_nm_per_s
        if settings.shaping == "whole_sum":
            # the loop's own rate limit off; run() applies it to the whole sum (WholeSumRateLimit)
            self.controller = EnergyAwareController(
                replace(self.controller.config, torque_rate_limit_nm_per_s=0.0), self.controller.robot)
        self.sim = Simulation.from_urdf(iiwa7_urdf_path(), settings.plant,
                                        joint_names=self.controller.joint_names)
        self.q_start_rad = np.array(IIWA7_START_POSE_RAD)
        self.points = self.controller.config.points
        self._point_body_ids = np.array([self.sim.body_id(p.link) for p in self.points])
        self._point_offsets = np.array([p.offset_in_link_m for p in self.points])
        self.walls = tuple(w for w in self.controller.config.walls if w.enabled)
        self.start_clearance_m = self._check_start_inside()
        self.plant = PlantStepper(self.sim, settings.command_delay_ticks)
        self.encoder = (EncoderModel(settings.encoder_resolution_rad, self.sim.timestep_s)
                        if settings.encoder_resolution_rad > 0.0 else None)
        self._scratch = mujoco.MjData(self.sim.model)   # for the resistibility of a shove
        self._dof = np.array([self.sim.model.jnt_dofadr[mujoco.mj_name2id(self.sim.model, mujoco.mjtObj.mjOBJ_JOINT, j)]
                              for j in self.controller.joint_names])
        self._qpos = np.array([self.sim.model.jnt_qposadr[mujoco.mj_name2id(self.sim.model, mujoco.mjtObj.mjOBJ_JOINT,
                                                                            j)]
                               for j in self.controller.joint_names])

    def holding_torques_nm(self, q_rows_rad: np.ndarray, link: str, forces_world_n: np.ndarray) -> np.ndarray:
        """Joint torques (T, n) that hold the plant still at each configuration of
        ``q_rows_rad`` (T, n) against ``forces_world_n`` (T, 3) on ``link``'s origin:
        g(q) − J_p(q)ᵀ F, J_p the world-frame Jacobian of the link origin (MuJoCo, the
        plant's own model)."""
        model, data = self.sim.model, self._scratch
        body = self.sim.body_id(link)
        jacp = np.zeros((3, model.nv))
        out = np.zeros((len(q_rows_rad), self.controller.n_joints))
        for i, (q, force) in enumerate(zip(q_rows_rad, forces_world_n)):
            data.qpos[:] = 0.0
            data.qpos[self._qpos] = q
            data.qvel[:] = 0.0
            mujoco.mj_forward(model, data)
            mujoco.mj_jacBody(model, data, jacp, None, body)
            gravity = data.qfrc_bias[self._dof]
            out[i] = shove_holding_torque_nm(jacp[:, self._dof], force, gravity)
        return out

    def _point_positions_m(self) -> np.ndarray:
        data = self.sim.data
        positions = data.xpos[self._point_body_ids].copy()
        if self._point_offsets.any():
            rotations = data.xmat[self._point_body_ids].reshape(-1, 3, 3)
            positions += np.einsum("kij,kj->ki", rotations, self._point_offsets)
        return positions

    def _check_start_inside(self) -> float:
        """Smallest signed distance of a constrained point at the start pose, > 0 or ConfigError."""
        self.sim.reset(self.q_start_rad)
        positions = self._point_positions_m()
        names = [p.name for p in self.points]
        worst = math.inf
        for wall in self.walls:
            for point in wall.point_names:
                distance = wall.signed_distance_m(positions[names.index(point)])
                if distance <= 0.0:
                    raise ConfigError(f"the start pose {list(self.q_start_rad)} puts point {point!r} "
                                      f"{-distance:.4f} m behind wall {wall.name!r}")
                worst = min(worst, distance)
        return worst

    def run(self, case: Case) -> dict:
        """Simulate one case; returns its metrics (JSON-ready, see :func:`.case_metrics.case_metrics`)."""
        settings, sim = self.settings, self.sim
        dt = sim.timestep_s
        n_steps = int(round(settings.seconds / dt))
        loop = ControlLoop(self.controller)
        loop.schedule_goal(case.goal, case.goal_time_s)
        closed = ClosedLoop(loop.step, self.plant, self.encoder)
        closed.reset(self.q_start_rad)
        shove = case.shove
        n_points = len(self.points)
        positions = np.full((n_steps, n_points, 3), np.nan)
        torques = np.full((n_steps, self.controller.n_joints), np.nan)
        q_plant = np.full((n_steps, self.controller.n_joints), np.nan)
        dq_plant = np.full((n_steps, self.controller.n_joints), np.nan)
        stored = np.full(n_steps, np.nan)
        kinetic = np.full(n_steps, np.nan)
        shoved = np.zeros(n_steps, dtype=bool)
        rate_limited = np.zeros(n_steps, dtype=bool)
        saturated = np.zeros(n_steps, dtype=bool)
        rate_deficit = np.zeros(n_steps)
        wall_active = np.zeros(n_steps, dtype=bool)
        error = None
        whole_sum = (WholeSumRateLimit(self.rate_limit_nm_per_s * dt, self.controller.torque_limits_nm)
                     if settings.shaping == "whole_sum" and self.rate_limit_nm_per_s > 0.0 else None)
        limits = self.controller.torque_limits_nm
        k = 0

        def command(step, time_s: float) -> np.ndarray:
            """Tick k's torque to send, recorded with its tick; a torque that is not finite
            is recorded and stops the run before the plant is stepped."""
            tick = step.tick
            stored[k] = tick.stored_energy_j
            kinetic[k] = tick.t_kinetic_j
            torque = step.torque_nm
            rate_limited[k] = step.rate_limited_joints.any()
            if whole_sum is not None:
                torque, limited = whole_sum(step)
                if limited is not None:
                    rate_limited[k] = limited
            torques[k] = torque
            if not np.all(np.isfinite(torque)):
                raise InputError(f"non-finite torque command {torque.tolist()} at t = {time_s:.3f} s")
            saturated[k] = bool(np.any(np.abs(torque) >= limits))
            wall_active[k] = bool(tick.wall_contacts)
            if rate_limited[k]:
                unlimited, _ = saturate_torque_nm(tick.torque_unsaturated_nm, limits)
                rate_deficit[k] = float(np.abs(unlimited - torque).max())
            return torque

        try:
            for k in range(n_steps):
                # the plant as the metrics see it at the start of the tick
                positions[k] = self._point_positions_m()
                q_plant[k], dq_plant[k] = sim.q_rad, sim.qd_rad_per_s
                force = shove.force_world_n(k * dt)
                sim.set_external_wrench(shove.link, force)
                closed.step(command)
                shoved[k] = bool(force.any())
        except (InputError, ConfigError, FloatingPointError) as exc:
            error = f"t = {k * dt:.3f} s: {exc}"
        metrics = case_metrics(self, positions, torques, stored, kinetic, shoved, dt)
        metrics.update(joint_metrics(self, q_plant, dq_plant, torques, dt, shove))
        metrics.update(resistibility_metrics(self, shove, q_plant, dt))
        metrics.update(
            command_delay_ticks=int(settings.command_delay_ticks), controller_loop_delay_ticks=(
                settings.told_delay_ticks if self.controller_knows_delay else None),
            encoder_resolution_rad=float(settings.encoder_resolution_rad))
        metrics.update(
            seed=case.seed, shaping=settings.shaping, rate_limit_nm_per_s=self.rate_limit_nm_per_s,
            goal_kind=case.goal_kind, error=error,
            goal_position_m=list(case.goal_position_m), goal_quaternion_xyzw=list(case.goal_quaternion_xyzw),
            goal_time_s=case.goal_time_s, shove=asdict(shove),
            rate_limited_ticks=int(rate_limited.sum()), saturated_ticks=int(saturated.sum()),
            wall_active_ticks=int(wall_active.sum()),
            rate_limited_ticks_with_wall_active=int((rate_limited & wall_active).sum()),
            max_rate_deficit_with_wall_active_nm=float(rate_deficit[wall_active].max(initial=0.0)),
        )
        return metrics


def run_seed(runner: CaseRunner, seed: int) -> dict:
    """Metrics of the case of ``seed`` on ``runner``."""
    case = make_case(seed, runner.settings.seconds, runner.controller.ee_pose(runner.q_start_rad).rotation)
    return runner.run(case)


def run_cases(seeds, settings: RunSettings) -> list[dict]:
    """Metrics of every seed's case, in the order of ``seeds``, one after the other in this
    process (many cases on many processes or machines: :func:`.campaign.run_campaign`)."""
    runner = CaseRunner(settings)
    return [run_seed(runner, int(s)) for s in seeds]
