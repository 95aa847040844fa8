"""Safety Monte Carlo: random goals and random shoves against the virtual walls.

Each case is drawn from its own integer seed, so any case can be replayed alone
(``--replay SEED``) and gives the same numbers. A case:

* starts the MuJoCo arm at rest at :data:`IIWA7_START_POSE_RAD` (checked to be inside
  every wall) and closes the loop with the core :class:`ControlLoop` in-process
  (:class:`..sim.closed_loop.ClosedLoop`) at the simulator's 1 kHz — no ROS, so it is
  fast and deterministic; the command computed from the state of tick k acts from
  tick k + d (``command_delay_ticks``, default 1: a real-time loop answering after the
  next state, FRI's one-cycle turnaround), and the controller is told that d
  (``loop_delay_ticks``) when its schema has it; with ``encoder_resolution_rad`` > 0 it
  sees quantised, differenced joint states;
* sends one random goal at ``goal_time_s``: a pose around the workspace, either inside
  the allowed region or 5–25 cm beyond one of the walls C1–C3 (the walls must hold);
  orientation = the start flange orientation turned by up to 0.5 rad;
* shoves one random link (link_3 … link_7) at its origin: random direction, peak
  0–150 N, 0.2–3 s long, ramped in and out linearly.

Measured per case, from the plant's link origins (MuJoCo, not the controller's model):

* **penetration** per wall: how far any constrained point got behind the wall's plane
  while its projection lies on the rectangle (target: 0), and the closest approach
  (clearance);
* **stored energy** T + λU (the controller's tick) outside the shoves vs E_max; T alone
  can exceed E_max while or just after someone shoves the arm, so the shove windows
  are left out (and reported separately);
* **torque**: every command finite, and max |τ| per joint vs the torque limits;
* **oscillation index**: wall-normal velocity reversals of points inside an activation
  zone beyond the one an approach-and-retreat needs, per second spent in zones;
* **every joint's oscillation** (:mod:`..experiments.oscillation`, the experiments'
  measures): velocity reversals in its joint-limit field, its velocity and commanded
  torque above 5 Hz over the whole run and outside the shove (a shove that throws the
  arm against a field makes a thump; a limit cycle goes on after it), judged against
  :data:`OSCILLATION_LIMITS` outside the shove;
* **resistibility** of the shove: the joint torques g(q) − J_p(q)ᵀ F that hold the arm
  still against the shove force F on its link origin, at the plant configurations
  while the shove is at its peak; resistible when every joint needs at most
  1 − :data:`RESISTIBILITY_MARGIN` of its torque limit at every one of them. A
  penetration in a resistible case is the controller's fault.

    scripts/safety_monte_carlo [--cases N] [--seconds S] [--compare-rate-limit]
                               [--delay D] [--encoder-resolution RAD]
                               [--scheduler tcp://HOST:8786 | --workers W | --in-process] [--resume]
    scripts/safety_monte_carlo --replay SEED

The cases run on ``dask.distributed`` (:mod:`.campaign`): a local cluster of one worker
process per core by default, an existing cluster with ``--scheduler`` (or
``DASK_SCHEDULER_ADDRESS``); the metrics are the same wherever a case ran. Reports
``results/safety/monte_carlo.json`` and ``monte_carlo.png``; the cases stream to
``monte_carlo.cases.jsonl`` as they finish (``--resume`` runs only the missing ones).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

import mujoco

from ..core.config import load_controller_config, parameter_specs
from ..core.control_loop import ControlLoop
from ..core.controller import EnergyAwareController
from ..core.errors import ConfigError, InputError
from ..core.iiwa7 import IIWA7_START_POSE_RAD
from ..core.pose import Pose
from ..core.saturation import saturate_torque_nm
from ..description import config_path, iiwa7_urdf_path, resolve_urdf
from ..experiments.oscillation import OscillationLimits, joint_oscillations
from ..sim.closed_loop import ClosedLoop
from ..sim.command_delay import MAX_DELAY_TICKS
from ..sim.encoder_model import EncoderModel
from ..sim.mujoco_plant import PlantOptions
from ..sim.plant_stepper import PlantStepper
from ..sim.simulation import Simulation

SHOVE_LINKS = ("link_3", "link_4", "link_5", "link_6", "link_7")
SHOVE_MAX_FORCE_N = 150.0
SHOVE_DURATION_S = (0.2, 3.0)
GOAL_KINDS = ("inside", "beyond_C1", "beyond_C2", "beyond_C3")
GOAL_KIND_PROBABILITIES = (0.4, 0.2, 0.2, 0.2)
# position boxes (base frame, m) the goals are drawn from, by kind; the walls of Table I
GOAL_BOXES_M = {
    "inside": ((0.20, -0.35, 0.20), (0.45, 0.35, 0.80)),
    "beyond_C1": ((0.55, -0.30, 0.20), (0.75, 0.30, 0.80)),
    "beyond_C2": ((0.10, -0.30, 0.95), (0.45, 0.30, 1.15)),
    "beyond_C3": ((0.25, -0.30, -0.15), (0.50, 0.30, 0.05)),
}
GOAL_MAX_TILT_RAD = 0.5
OSCILLATION_DEADBAND_M_PER_S = 0.005   # wall-normal speeds below this are not a direction
HIGH_FREQUENCY_HZ = 5.0
RESISTIBILITY_MARGIN = 0.1
"""A shove is resistible when holding the arm still against it needs at most
(1 − margin) of every joint's torque limit: the rest is what the controller needs
beyond a static hold to stop the arm, which is moving when the shove peaks."""
OSCILLATION_LIMITS = OscillationLimits()
SHOVE_SETTLE_S = 0.5   # after a shove ends, the arm's rebound off a field is still the shove's
LOOP_DELAY_PARAMETER = "loop_delay_ticks"
DEFAULT_SEED = 20200
DEFAULT_OUTPUT = Path("results") / "safety"
SHAPINGS = ("core", "whole_sum")


# ---------------------------------------------------------------------------------- the cases
@dataclass(frozen=True)
class Shove:
    """A push on one link's origin: linear ramp up, hold, linear ramp down."""

    link: str
    direction: tuple[float, float, float]   # unit, world frame
    peak_force_n: float
    start_s: float
    duration_s: float
    ramp_s: float

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def force_world_n(self, time_s: float) -> np.ndarray:
        into = time_s - self.start_s
        if into <= 0.0 or time_s >= self.end_s:
            return np.zeros(3)
        scale = min(1.0, into / self.ramp_s, (self.end_s - time_s) / self.ramp_s)
        return scale * self.peak_force_n * np.asarray(self.direction)


@dataclass(frozen=True)
class Case:
    """One Monte Carlo case, entirely determined by ``seed`` and the run length."""

    seed: int
    goal_kind: str
    goal_position_m: tuple[float, float, float]
    goal_quaternion_xyzw: tuple[float, float, float, float]
    goal_time_s: float
    shove: Shove

    @property
    def goal(self) -> Pose:
        return Pose.from_position_quaternion(self.goal_position_m, self.goal_quaternion_xyzw)


def _random_unit_vector(rng: np.random.Generator) -> np.ndarray:
    vector = rng.normal(size=3)
    return vector / np.linalg.norm(vector)


def _rotation_about(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    x, y, z = axis
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * skew + (1.0 - math.cos(angle_rad)) * skew @ skew


def make_case(seed: int, seconds: float, start_rotation: np.ndarray) -> Case:
    """Draw the case of ``seed`` for a run of ``seconds`` (≥ 2.5 s).

    The shove fits in the run with at least 1 s before its start and 0.5 s after its
    end to see the arm recover; its duration is shortened when the run is too short.

    Raises:
        InputError: ``seed`` negative or ``seconds`` too short.
    """
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise InputError(f"seed must be an integer >= 0, got {seed!r}")
    if not (np.isfinite(seconds) and seconds >= 2.5):
        raise InputError(f"a case needs at least 2.5 s, got seconds = {seconds!r}")
    rng = np.random.default_rng(int(seed))
    kind = str(rng.choice(GOAL_KINDS, p=GOAL_KIND_PROBABILITIES))
    low, high = GOAL_BOXES_M[kind]
    position = rng.uniform(low, high)
    tilt = _rotation_about(_random_unit_vector(rng), rng.uniform(0.0, GOAL_MAX_TILT_RAD))
    goal = Pose(position, tilt @ start_rotation)
    goal_time_s = float(rng.uniform(0.0, 0.5))

    link = str(rng.choice(SHOVE_LINKS))
    direction = _random_unit_vector(rng)
    peak = float(rng.uniform(0.0, SHOVE_MAX_FORCE_N))
    duration = float(rng.uniform(*SHOVE_DURATION_S))
    earliest, latest_end = 1.0, seconds - 0.5
    duration = min(duration, latest_end - earliest)
    start = float(rng.uniform(earliest, latest_end - duration))
    ramp = min(0.2, duration / 4.0)
    shove = Shove(link, tuple(float(v) for v in direction), peak, start, duration, ramp)
    return Case(int(seed), kind, tuple(float(v) for v in position),
                tuple(float(v) for v in goal.quaternion_xyzw), goal_time_s, shove)


# ---------------------------------------------------------------------------------- one run
@dataclass(frozen=True)
class RunSettings:
    """What every case of a run shares."""

    seconds: float = 6.0
    config_file: str = ""                     # empty = the packaged config/iiwa7.yaml
    torque_rate_limit_nm_per_s: float | None = None   # None = the config's
    plant: PlantOptions = field(default_factory=PlantOptions)
    shaping: str = "core"
    """``core``: the ControlLoop's shaping (task torques → rate limit, + constraint fields →
    saturation). ``whole_sum``: the shaping the core had before the Monte Carlo's finding,
    reproduced here for comparison — the rate limit on the whole sum, fields included."""
    command_delay_ticks: int = 1
    """d: the command computed from the state of tick k acts from tick k + d
    (:class:`~..sim.command_delay.CommandDelay`); 1 = a real-time loop's answer after the
    next state, FRI's one-cycle turnaround. The controller is told the same d
    (``loop_delay_ticks``) when its configuration knows that parameter."""
    controller_loop_delay_ticks: int | None = None
    """The delay the controller is told (``loop_delay_ticks``); None = ``command_delay_ticks``.
    A smaller value than the plant's delay shows what caps designed for a shorter delay do."""
    controller_overrides: dict = field(default_factory=dict)
    """Further controller parameters (e.g. ``{"stability_caps": False}``: the paper's gains)."""
    encoder_resolution_rad: float = 0.0
    """> 0: the controller gets quantised positions and differenced velocities
    (:class:`~..sim.encoder_model.EncoderModel`); 0: the plant's exact q and q̇."""

    def __post_init__(self) -> None:
        if self.shaping not in SHAPINGS:
            raise InputError(f"shaping must be one of {SHAPINGS}, got {self.shaping!r}")
        if not (np.isfinite(self.seconds) and self.seconds > 0.0):
            raise InputError(f"seconds must be finite and > 0, got {self.seconds!r}")
        d = self.command_delay_ticks
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 0 <= d <= MAX_DELAY_TICKS:
            raise InputError(f"command_delay_ticks must be a whole number in [0, {MAX_DELAY_TICKS}], got {d!r}")
        told = self.controller_loop_delay_ticks
        if told is not None and (isinstance(told, bool) or not isinstance(told, (int, np.integer))
                                 or not 0 <= told <= MAX_DELAY_TICKS):
            raise InputError(f"controller_loop_delay_ticks must be None or a whole number in [0, {MAX_DELAY_TICKS}], "
                             f"got {told!r}")
        r = self.encoder_resolution_rad
        if isinstance(r, bool) or not isinstance(r, (int, float, np.floating)) or not (np.isfinite(r) and r >= 0.0):
            raise InputError(f"encoder_resolution_rad must be finite and >= 0, got {r!r}")

    @property
    def told_delay_ticks(self) -> int:
        return int(self.command_delay_ticks if self.controller_loop_delay_ticks is None
                   else self.controller_loop_delay_ticks)

    def resolved_config(self) -> Path:
        return Path(self.config_file) if self.config_file else config_path("iiwa7.yaml")


class WholeSumRateLimit:
    """The rate limit on the whole sum (``shaping: whole_sum``), to compare with the core's
    shaping, which exempts the constraint fields: each joint's whole command changes by at
    most ``max_change_nm`` per tick (not the first tick after an activation), then is
    saturated to ``torque_limits_nm``. The core's own rate limit is off in this mode."""

    def __init__(self, max_change_nm: float, torque_limits_nm: np.ndarray):
        self.max_change_nm = max_change_nm
        self.torque_limits_nm = torque_limits_nm
        self.last_nm: np.ndarray | None = None

    def __call__(self, step) -> tuple[np.ndarray, bool | None]:
        """(torque to send, whether the limit held a joint back; None when it did not apply)."""
        command = step.tick.torque_unsaturated_nm
        limited = None
        if self.last_nm is not None and not step.activated:
            change = command - self.last_nm
            limited = bool(np.any(np.abs(change) > self.max_change_nm))
            command = self.last_nm + np.clip(change, -self.max_change_nm, self.max_change_nm)
        torque, _ = saturate_torque_nm(command, self.torque_limits_nm)
        self.last_nm = torque
        return torque, limited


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
        """Simulate one case; returns its metrics (JSON-ready, see :func:`case_metrics`)."""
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


# ---------------------------------------------------------------------------------- metrics
def _wall_geometry(wall, positions: np.ndarray):
    """(normal coordinate (T, P), on-the-rectangle mask (T, P)) of points (T, P, 3)."""
    local = np.einsum("ij,tpj->tpi", wall.axes, positions - wall.center_m)
    on_rectangle = np.all(np.abs(local[..., :2]) <= wall.half_extents_m, axis=-1)
    return local[..., 2], on_rectangle


def _extra_reversals(normal_m: np.ndarray, zone: np.ndarray, dt: float) -> int:
    """Wall-normal velocity reversals inside the zone beyond one per zone visit."""
    velocity = np.diff(normal_m) / dt
    inside = zone[1:] & zone[:-1]
    direction = np.where(np.abs(velocity) > OSCILLATION_DEADBAND_M_PER_S, np.sign(velocity), 0.0)
    extra = 0
    # visits = maximal runs of consecutive in-zone velocity samples
    edges = np.flatnonzero(np.diff(np.concatenate(([0], inside.astype(np.int8), [0]))))
    for begin, end in zip(edges[::2], edges[1::2]):
        signs = direction[begin:end]
        signs = signs[signs != 0.0]
        reversals = int(np.count_nonzero(signs[1:] != signs[:-1]))
        extra += max(0, reversals - 1)
    return extra


def _fft_high_frequency_rms_nm(torques: np.ndarray, dt: float) -> float:
    """Largest RMS, over joints, of the command's content above 5 Hz by an FFT of the
    whole record (the definition of earlier reports, kept for comparison). A record that
    does not end where it began — a goal reached, a posture changed — spreads its
    end-to-start jump over every band: a jump of A N m alone reads about A/25 N m here
    in a 6 s case. The criteria use :func:`..experiments.oscillation.high_frequency_rms`."""
    n = torques.shape[0]
    if n < 16:
        return 0.0
    spectrum = np.fft.rfft(torques - torques.mean(axis=0), axis=0)
    high = np.fft.rfftfreq(n, dt) > HIGH_FREQUENCY_HZ
    # Parseval: mean square of the signal = (2 / n^2) sum |X_k|^2 over positive frequencies
    mean_square = 2.0 * (np.abs(spectrum[high]) ** 2).sum(axis=0) / n ** 2
    return float(np.sqrt(mean_square.max()))


def case_metrics(runner: CaseRunner, positions, torques, stored, kinetic, shoved, dt) -> dict:
    """Penetration and clearance per wall, energy, torque and oscillation of one run.

    Ticks never reached (a run stopped by an error) are NaN and left out; a non-finite
    command is kept, so it shows as ``all_torques_finite: false``.
    """
    reached = np.isfinite(stored)
    positions = positions[reached]
    names = [p.name for p in runner.points]
    penetration, clearance, deepest_point, extra_reversals, approach = {}, {}, {}, 0, {}
    zone_samples = 0
    for wall in runner.walls:
        columns = [names.index(p) for p in wall.point_names]
        normal, on_rectangle = _wall_geometry(wall, positions[:, columns])
        depth = np.where(on_rectangle, -normal, -np.inf)
        worst = np.unravel_index(np.argmax(depth), depth.shape) if depth.size else None
        penetration[wall.name] = float(max(0.0, depth[worst])) if worst is not None else 0.0
        deepest_point[wall.name] = wall.point_names[worst[1]] if penetration[wall.name] > 0.0 else None
        clearance[wall.name] = float(np.where(on_rectangle, normal, np.inf).min(initial=np.inf))
        zone = on_rectangle & (normal < wall.activation_distance_m)
        zone_samples += int(zone.sum())
        # fastest approach inside the zone: what the field has to stop within its depth
        closing = -np.diff(normal, axis=0) / dt
        inside = zone[1:] & zone[:-1]
        approach[wall.name] = float(closing[inside].max(initial=0.0)) if closing.size else 0.0
        for column in range(zone.shape[1]):
            extra_reversals += _extra_reversals(normal[:, column], zone[:, column], dt)
    zone_s = zone_samples * dt
    finite_torque = bool(np.all(np.isfinite(torques[reached])))
    limits = runner.controller.torque_limits_nm
    torque_ratio = (np.nanmax(np.abs(torques[reached]), axis=0) / limits) if reached.any() \
        else np.full(limits.shape, np.nan)
    outside = reached & ~shoved
    during = reached & shoved
    # after a shove the arm keeps the kinetic energy the shove put in; the controller's
    # bound applies again from the first tick at which T is back at or below E_max
    e_max = runner.controller.config.energy_limit_j
    recovering = np.zeros_like(shoved)
    release_indices = np.flatnonzero(shoved[:-1] & ~shoved[1:]) + 1
    release = int(release_indices[0]) if release_indices.size else None
    recovery_s = None
    if shoved.any():
        first_shoved = int(np.flatnonzero(shoved)[0])
        if release is None:
            recovering[first_shoved:] = True
        else:
            back = np.flatnonzero(reached[release:] & (kinetic[release:] <= e_max))
            end = release + int(back[0]) if back.size else len(shoved)
            recovering[first_shoved:end] = True
            recovery_s = float((end - release) * dt) if back.size else None
    settled = reached & ~recovering
    after_release = reached[release:] & ~shoved[release:] if release is not None else np.zeros(0, dtype=bool)
    kinetic_after = kinetic[release:][after_release] if release is not None else np.zeros(0)
    return {
        "simulated_s": float(reached.sum() * dt),
        "penetration_m": penetration,
        "deepest_point": deepest_point,
        "clearance_m": {k: (v if np.isfinite(v) else None) for k, v in clearance.items()},
        "max_stored_energy_outside_shoves_j": float(stored[outside].max(initial=0.0)),
        "max_stored_energy_after_recovery_j": float(stored[settled].max(initial=0.0)),
        "max_kinetic_energy_outside_shoves_j": float(kinetic[outside].max(initial=0.0)),
        "max_stored_energy_during_shoves_j": float(stored[during].max(initial=0.0)),
        "kinetic_energy_at_release_j": float(kinetic_after[0]) if kinetic_after.size else None,
        "kinetic_energy_gain_after_release_j": (float(kinetic_after.max() - kinetic_after[0])
                                                if kinetic_after.size else None),
        "recovery_s": recovery_s,
        "all_torques_finite": finite_torque,
        "max_torque_over_limit": [float(v) for v in torque_ratio],
        "in_zone_point_s": zone_s,
        "max_approach_speed_in_zone_m_per_s": approach,
        "extra_wall_normal_reversals": int(extra_reversals),
        "oscillation_index_per_s": float(extra_reversals / zone_s) if zone_s > 0.0 else 0.0,
        "high_frequency_torque_rms_fft_nm": _fft_high_frequency_rms_nm(torques[reached], dt),
    }


def controller_knows_loop_delay() -> bool:
    """Whether the controller's parameter schema has ``loop_delay_ticks`` (the delay its
    velocity-feedback caps are designed for)."""
    return any(spec.name == LOOP_DELAY_PARAMETER for spec in parameter_specs())


def joint_metrics(runner: CaseRunner, q_rad, dq_rad_per_s, torques_nm, dt: float, shove: Shove | None = None) -> dict:
    """Every joint's oscillation (:func:`..experiments.oscillation.joint_oscillations`)
    from the plant's q, q̇ and the commanded torques, over the ticks the run reached:
    velocity reversals in the joint-limit field, velocity and command above 5 Hz over
    the whole run, and the same RMS outside the shove (before it, and from
    :data:`SHOVE_SETTLE_S` after its end): a shove that throws the arm against a field
    makes a thump, a limit cycle goes on after it. What exceeds :data:`OSCILLATION_LIMITS`
    outside the shove is the case's ``oscillation_failures``."""
    reached = np.all(np.isfinite(q_rad), axis=1) & np.all(np.isfinite(torques_nm), axis=1)
    names = runner.controller.joint_names
    field = runner.controller.joint_limit_field
    time_s = np.flatnonzero(reached) * dt
    n = len(names)
    if time_s.size < 4:
        return {"joint_reversals_in_field": [0] * n, "joint_velocity_high_frequency_rms_rad_per_s": [0.0] * n,
                "joint_command_high_frequency_rms_nm": [0.0] * n, "high_frequency_torque_rms_nm": 0.0,
                "joint_velocity_high_frequency_rms_outside_shove_rad_per_s": [0.0] * n,
                "joint_command_high_frequency_rms_outside_shove_nm": [0.0] * n,
                "high_frequency_torque_rms_outside_shove_nm": 0.0, "oscillation_failures": []}
    arguments = (names, time_s, q_rad[reached], dq_rad_per_s[reached], field.lower_rad, field.upper_rad,
                 field.activation_distance_rad, time_s, torques_nm[reached])
    whole = joint_oscillations(*arguments)
    exclude = ((shove.start_s, shove.end_s + SHOVE_SETTLE_S),) if shove is not None else ()
    quiet = joint_oscillations(*arguments, exclude_s=exclude)
    command = [m.command_high_frequency_rms_nm for m in whole]
    command_quiet = [m.command_high_frequency_rms_nm for m in quiet]
    return {
        "joint_reversals_in_field": [m.reversals_in_field for m in whole],
        "joint_velocity_high_frequency_rms_rad_per_s": [m.velocity_high_frequency_rms_rad_per_s for m in whole],
        "joint_command_high_frequency_rms_nm": command,
        "high_frequency_torque_rms_nm": float(max(command)),
        "joint_velocity_high_frequency_rms_outside_shove_rad_per_s": [m.velocity_high_frequency_rms_rad_per_s
                                                                       for m in quiet],
        "joint_command_high_frequency_rms_outside_shove_nm": command_quiet,
        "high_frequency_torque_rms_outside_shove_nm": float(max(command_quiet)),
        "oscillation_failures": [f for m in quiet for f in m.failures(OSCILLATION_LIMITS)],
    }


def shove_holding_torque_nm(jacobian_p, force_world_n, gravity_nm) -> np.ndarray:
    """Joint torques that hold the arm still against a force ``force_world_n`` (3,) on a
    point whose world-frame position Jacobian is ``jacobian_p`` (3, n), with gravity
    torques ``gravity_nm`` (n,): τ = g(q) − J_pᵀ F (the plant's M q̈ + g = τ + J_pᵀ F at rest)."""
    jacobian_p = np.asarray(jacobian_p, dtype=float)
    return np.asarray(gravity_nm, dtype=float) - jacobian_p.T @ np.asarray(force_world_n, dtype=float)


def classify_shove(holding_torques_nm, torque_limits_nm, margin: float = RESISTIBILITY_MARGIN) -> dict:
    """Whether the joints can resist a shove, from the holding torques (T, n) at the
    configurations while it is at its peak (:meth:`CaseRunner.holding_torques_nm`):
    resistible when at every one of them every |τ_j| ≤ (1 − ``margin``) τ_limit,j.
    Also the worst ratio |τ_j| / τ_limit,j and its joint.

    Raises:
        InputError: no configuration, shapes that do not match, or a margin outside [0, 1).
    """
    holding = np.atleast_2d(np.asarray(holding_torques_nm, dtype=float))
    limits = np.asarray(torque_limits_nm, dtype=float)
    if holding.size == 0 or holding.shape[1] != limits.shape[0]:
        raise InputError(f"holding torques of shape {holding.shape} do not match {limits.shape[0]} torque limits")
    if not (0.0 <= margin < 1.0):
        raise InputError(f"resistibility margin must be in [0, 1), got {margin!r}")
    if not (np.all(np.isfinite(holding)) and np.all(limits > 0.0)):
        raise InputError("holding torques must be finite and torque limits > 0")
    ratio = np.abs(holding) / limits
    tick, joint = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    worst = float(ratio[tick, joint])
    return {"resistible": bool(worst <= 1.0 - margin), "holding_torque_over_limit": worst,
            "worst_joint": int(joint), "margin": float(margin)}


def resistibility_metrics(runner: CaseRunner, shove: Shove, q_rad: np.ndarray, dt: float,
                          max_configurations: int = 200) -> dict:
    """:func:`classify_shove` of ``shove`` at the plant configurations of the ticks at
    which it was at its peak (at most ``max_configurations`` of them, evenly spread)."""
    times = np.arange(q_rad.shape[0]) * dt
    magnitudes = np.array([np.linalg.norm(shove.force_world_n(t)) for t in times])
    reached = np.all(np.isfinite(q_rad), axis=1)
    if shove.peak_force_n <= 0.0 or not (reached & (magnitudes > 0.0)).any():
        return {"shove_resistible": True, "shove_holding_torque_over_limit": 0.0, "shove_worst_joint": None}
    at_peak = reached & (magnitudes >= magnitudes[reached].max() * (1.0 - 1e-9))
    ticks = np.flatnonzero(at_peak)
    ticks = ticks[np.unique(np.linspace(0, ticks.size - 1, min(ticks.size, max_configurations)).astype(int))]
    forces = np.array([shove.force_world_n(times[k]) for k in ticks])
    holding = runner.holding_torques_nm(q_rad[ticks], shove.link, forces)
    verdict = classify_shove(holding, runner.controller.torque_limits_nm)
    return {"shove_resistible": verdict["resistible"],
            "shove_holding_torque_over_limit": verdict["holding_torque_over_limit"],
            "shove_worst_joint": runner.controller.joint_names[verdict["worst_joint"]]}


# ---------------------------------------------------------------------------------- many runs
def run_seed(runner: CaseRunner, seed: int) -> dict:
    """Metrics of the case of ``seed`` on ``runner``."""
    case = make_case(seed, runner.settings.seconds, runner.controller.ee_pose(runner.q_start_rad).rotation)
    return runner.run(case)


def run_cases(seeds, settings: RunSettings) -> list[dict]:
    """Metrics of every seed's case, in the order of ``seeds``, one after the other in this
    process (many cases on many processes or machines: :func:`.campaign.run_campaign`)."""
    runner = CaseRunner(settings)
    return [run_seed(runner, int(s)) for s in seeds]


def _worst_and_centre(results: list[dict], key: str, centre=np.median, centre_name: str = "median") -> dict:
    """The largest value of a per-case metric, its case's seed, and the median (or mean) over the cases."""
    worst = max(results, key=lambda r: r[key])
    return {"max": worst[key], "seed": worst["seed"], centre_name: float(centre([r[key] for r in results]))}


def _per_joint_summary(results: list[dict], key: str) -> dict:
    """Per joint: the median and the largest of a per-joint metric over the cases, and the largest's seed."""
    values = np.array([r[key] for r in results])
    return {"median": [float(v) for v in np.median(values, axis=0)], "max": [float(v) for v in values.max(axis=0)],
            "seed": [int(results[i]["seed"]) for i in values.argmax(axis=0)]}


def aggregate(results: list[dict], e_max_j: float) -> dict:
    """The run's worst numbers, and every case that penetrated or failed, with its seed."""
    walls = list(results[0]["penetration_m"]) if results else []
    summary = {"cases": len(results), "e_max_j": e_max_j}
    summary["max_penetration_m"] = {}
    summary["min_clearance_m"] = {}
    for wall in walls:
        worst = max(results, key=lambda r: r["penetration_m"][wall])
        summary["max_penetration_m"][wall] = {"value": worst["penetration_m"][wall], "seed": worst["seed"]}
        clear = [r["clearance_m"][wall] for r in results if r["clearance_m"][wall] is not None]
        closest = min((r for r in results if r["clearance_m"][wall] is not None),
                      key=lambda r: r["clearance_m"][wall], default=None)
        summary["min_clearance_m"][wall] = (
            {"value": min(clear), "seed": closest["seed"]} if closest is not None else None)
    summary["penetrating_cases"] = [
        {"seed": r["seed"], "penetration_m": {w: v for w, v in r["penetration_m"].items() if v > 0.0},
         "deepest_point": {w: p for w, p in r["deepest_point"].items() if p}, "shove": r["shove"],
         "goal_kind": r["goal_kind"]}
        for r in results if any(v > 0.0 for v in r["penetration_m"].values())]
    summary["failed_cases"] = [{"seed": r["seed"], "error": r["error"]} for r in results if r["error"]]
    energy = max(results, key=lambda r: r["max_stored_energy_outside_shoves_j"])
    summary["max_stored_energy_outside_shoves_j"] = {
        "value": energy["max_stored_energy_outside_shoves_j"], "seed": energy["seed"]}
    summary["cases_over_e_max_outside_shoves"] = [
        r["seed"] for r in results if r["max_stored_energy_outside_shoves_j"] > e_max_j * (1.0 + 1e-9)]
    settled = max(results, key=lambda r: r["max_stored_energy_after_recovery_j"])
    summary["max_stored_energy_after_recovery_j"] = {
        "value": settled["max_stored_energy_after_recovery_j"], "seed": settled["seed"]}
    summary["cases_over_e_max_after_recovery"] = [
        r["seed"] for r in results if r["max_stored_energy_after_recovery_j"] > e_max_j * (1.0 + 1e-9)]
    gains = [r for r in results if r["kinetic_energy_gain_after_release_j"] is not None]
    gain = max(gains, key=lambda r: r["kinetic_energy_gain_after_release_j"], default=None)
    summary["max_kinetic_energy_gain_after_release_j"] = (
        {"value": gain["kinetic_energy_gain_after_release_j"], "seed": gain["seed"]} if gain else None)
    recoveries = [r["recovery_s"] for r in results if r["recovery_s"] is not None]
    summary["max_recovery_s"] = max(recoveries, default=0.0)
    summary["max_stored_energy_during_shoves_j"] = max(r["max_stored_energy_during_shoves_j"] for r in results)
    summary["all_torques_finite"] = all(r["all_torques_finite"] for r in results)
    ratios = np.array([r["max_torque_over_limit"] for r in results])
    summary["max_torque_over_limit_per_joint"] = [float(v) for v in np.nanmax(ratios, axis=0)]
    summary["cases_at_a_torque_limit"] = int(sum(max(r["max_torque_over_limit"]) >= 1.0 - 1e-9 for r in results))
    summary["oscillation_index_per_s"] = _worst_and_centre(results, "oscillation_index_per_s", np.mean, "mean")
    summary["high_frequency_torque_rms_nm"] = _worst_and_centre(results, "high_frequency_torque_rms_nm")
    summary["joint_command_high_frequency_rms_nm"] = _per_joint_summary(results, "joint_command_high_frequency_rms_nm")
    summary["joint_velocity_high_frequency_rms_rad_per_s"] = _per_joint_summary(
        results, "joint_velocity_high_frequency_rms_rad_per_s")
    summary["max_joint_reversals_in_field"] = [int(v) for v in
                                               np.array([r["joint_reversals_in_field"] for r in results]).max(axis=0)]
    summary["high_frequency_torque_rms_outside_shove_nm"] = _worst_and_centre(
        results, "high_frequency_torque_rms_outside_shove_nm")
    fft = _worst_and_centre(results, "high_frequency_torque_rms_fft_nm")
    summary["high_frequency_torque_rms_fft_nm"] = {"max": fft["max"], "median": fft["median"]}
    summary["oscillation_limits"] = asdict(OSCILLATION_LIMITS)
    summary["oscillating_cases"] = [{"seed": r["seed"], "failures": r["oscillation_failures"]}
                                    for r in results if r["oscillation_failures"]]
    # penetration judged on the shoves the joints can resist (classify_shove)
    resistible = [r for r in results if r["shove_resistible"]]
    summary["resistibility_margin"] = RESISTIBILITY_MARGIN
    summary["resistible_cases"] = len(resistible)
    summary["irresistible_cases"] = [
        {"seed": r["seed"], "holding_torque_over_limit": r["shove_holding_torque_over_limit"],
         "joint": r["shove_worst_joint"], "penetration_m": max(r["penetration_m"].values(), default=0.0)}
        for r in results if not r["shove_resistible"]]
    summary["penetrating_resistible_cases"] = [
        {"seed": r["seed"], "penetration_m": {w: v for w, v in r["penetration_m"].items() if v > 0.0},
         "holding_torque_over_limit": r["shove_holding_torque_over_limit"],
         "max_approach_speed_in_zone_m_per_s": r["max_approach_speed_in_zone_m_per_s"]}
        for r in resistible if any(v > 0.0 for v in r["penetration_m"].values())]
    deepest = max(results, key=lambda r: max(r["penetration_m"].values(), default=0.0), default=None)
    summary["worst_case"] = None if deepest is None else {
        "seed": deepest["seed"], "penetration_m": max(deepest["penetration_m"].values(), default=0.0),
        "wall": max(deepest["penetration_m"], key=deepest["penetration_m"].get) if deepest["penetration_m"] else None,
        "resistible": deepest["shove_resistible"],
        "holding_torque_over_limit": deepest["shove_holding_torque_over_limit"],
        "high_frequency_torque_rms_nm": deepest["high_frequency_torque_rms_nm"]}
    summary["command_delay_ticks"] = results[0]["command_delay_ticks"] if results else None
    summary["controller_loop_delay_ticks"] = results[0]["controller_loop_delay_ticks"] if results else None
    summary["encoder_resolution_rad"] = results[0]["encoder_resolution_rad"] if results else None
    summary["rate_limited_ticks_with_wall_active"] = int(sum(r["rate_limited_ticks_with_wall_active"]
                                                             for r in results))
    summary["wall_active_ticks"] = int(sum(r["wall_active_ticks"] for r in results))
    summary["max_rate_deficit_with_wall_active_nm"] = max(r["max_rate_deficit_with_wall_active_nm"]
                                                          for r in results)
    return summary


# ---------------------------------------------------------------------------------- report
def plot_report(report: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {"as configured": report["cases"]}
    runs.update({name: variant["cases"] for name, variant in report.get("variants", {}).items()})
    e_max = report["aggregate"]["e_max_j"]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    ax = axes[0, 0]
    for (label, cases), marker in zip(runs.items(), ("o", "x", "+")):
        for wall, colour in zip(cases[0]["clearance_m"], ("C0", "C1", "C2")):
            values = [c["clearance_m"][wall] if c["clearance_m"][wall] is not None else np.nan for c in cases]
            ax.plot(np.array(values) * 1000, marker, color=colour, ms=4, ls="none", label=f"{wall}, {label}")
    ax.axhline(0.0, color="k", lw=1)
    ax.set(title="closest approach to each wall (< 0 = penetration)", xlabel="case", ylabel="clearance (mm)")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    cases = report["cases"]
    ax.plot([c["max_stored_energy_outside_shoves_j"] for c in cases], "o", ms=4, label="shove-free ticks")
    ax.plot([c["max_stored_energy_after_recovery_j"] for c in cases], "s", ms=3, label="after T ≤ E_max again")
    ax.plot([c["max_stored_energy_during_shoves_j"] for c in cases], ".", ms=4, alpha=0.5, label="during shoves")
    ax.axhline(e_max, color="r", lw=1, label="E_max")
    ax.set(title="largest stored energy T + λU", xlabel="case", ylabel="J", yscale="log")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    ratios = np.array([c["max_torque_over_limit"] for c in cases])
    ax.boxplot(ratios, tick_labels=[f"A{i + 1}" for i in range(ratios.shape[1])])
    ax.axhline(1.0, color="r", lw=1)
    ax.set(title="largest |τ| / limit per case", ylabel="ratio")
    ax = axes[1, 1]
    ax.plot([c["oscillation_index_per_s"] for c in cases], "o", ms=4, label="extra wall-normal reversals / s in zone")
    ax.plot([c["high_frequency_torque_rms_nm"] for c in cases], ".", ms=4,
            label="commanded torque RMS above 5 Hz, worst joint, whole run (N m)")
    ax.plot([c["high_frequency_torque_rms_outside_shove_nm"] for c in cases], "x", ms=4,
            label="... outside the shove (N m)")
    ax.axhline(OSCILLATION_LIMITS.max_command_high_frequency_rms_nm, color="r", lw=1)
    ax.set(title="oscillation", xlabel="case", yscale="log")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _print_summary(label: str, summary: dict) -> None:
    print(f"{label}: {summary['cases']} cases")
    for wall, worst in summary["max_penetration_m"].items():
        clear = summary["min_clearance_m"][wall]
        clear_text = f"{1000 * clear['value']:.2f} mm (seed {clear['seed']})" if clear else "never on it"
        print(f"  {wall}: max penetration {1000 * worst['value']:.2f} mm (seed {worst['seed']}), "
              f"closest approach {clear_text}")
    energy = summary["max_stored_energy_outside_shoves_j"]
    settled = summary["max_stored_energy_after_recovery_j"]
    gain = summary["max_kinetic_energy_gain_after_release_j"]
    print(f"  stored energy T + lambda U (E_max {summary['e_max_j']} J): shove-free ticks max {energy['value']:.3f} J "
          f"(seed {energy['seed']}; over E_max: {len(summary['cases_over_e_max_outside_shoves'])} cases); "
          f"after T fell back to E_max: max {settled['value']:.4f} J (seed {settled['seed']}; over: "
          f"{summary['cases_over_e_max_after_recovery'] or 'none'}); "
          f"longest recovery {summary['max_recovery_s']:.2f} s")
    if gain:
        print(f"  largest kinetic energy gain after a release: {gain['value']:.3f} J (seed {gain['seed']})")
    print(f"  torques finite: {summary['all_torques_finite']}; max |tau|/limit per joint "
          + " ".join(f"{v:.2f}" for v in summary["max_torque_over_limit_per_joint"]))
    osc = summary["oscillation_index_per_s"]
    hf = summary["high_frequency_torque_rms_nm"]
    print(f"  delay {summary['command_delay_ticks']} ticks "
          f"(controller told: {summary['controller_loop_delay_ticks']}), "
          f"encoder resolution {summary['encoder_resolution_rad']:g} rad")
    print(f"  oscillation index: max {osc['max']:.3f}/s (seed {osc['seed']}), mean {osc['mean']:.3f}/s; "
          f"commanded torque RMS above 5 Hz (worst joint of a case): median {hf['median']:.3f} N m, "
          f"max {hf['max']:.2f} N m (seed {hf['seed']}); by FFT of the record (earlier reports): median "
          f"{summary['high_frequency_torque_rms_fft_nm']['median']:.2f}, max "
          f"{summary['high_frequency_torque_rms_fft_nm']['max']:.2f} N m")
    quiet = summary["high_frequency_torque_rms_outside_shove_nm"]
    print(f"  ... outside the shove (before it and from {SHOVE_SETTLE_S} s after it): "
          f"median {quiet['median']:.3f} N m, max {quiet['max']:.2f} N m (seed {quiet['seed']})")
    torque_hf = summary["joint_command_high_frequency_rms_nm"]
    velocity_hf = summary["joint_velocity_high_frequency_rms_rad_per_s"]
    print("  per joint, median / max: torque above 5 Hz "
          + " ".join(f"{a:.3f}/{b:.2f}" for a, b in zip(torque_hf["median"], torque_hf["max"]))
          + " N m; velocity above 5 Hz "
          + " ".join(f"{a:.4f}/{b:.3f}" for a, b in zip(velocity_hf["median"], velocity_hf["max"]))
          + " rad/s; reversals in the joint-limit field max "
          + " ".join(map(str, summary["max_joint_reversals_in_field"])))
    print(f"  cases over an oscillation limit: {len(summary['oscillating_cases'])}"
          + (" (" + ", ".join(str(c["seed"]) for c in summary["oscillating_cases"][:20]) + ")"
             if summary["oscillating_cases"] else ""))
    worst = summary["worst_case"]
    print(f"  shoves the joints can resist (margin {summary['resistibility_margin']:.0%}): "
          f"{summary['resistible_cases']} of {summary['cases']}; penetrating among them: "
          f"{[c['seed'] for c in summary['penetrating_resistible_cases']] or 'none'}; "
          f"worst case: seed {worst['seed']}, "
          f"{1000 * worst['penetration_m']:.2f} mm ({worst['wall']}), "
          f"{'resistible' if worst['resistible'] else 'irresistible'} "
          f"(holding torque {worst['holding_torque_over_limit']:.2f} of a limit)")
    print(f"  rate-limited ticks while a wall field acts: {summary['rate_limited_ticks_with_wall_active']} of "
          f"{summary['wall_active_ticks']} "
          f"(largest hold-back {summary['max_rate_deficit_with_wall_active_nm']:.2f} N m)")
    if summary["penetrating_cases"]:
        print("  penetrating cases (replay with --replay SEED): "
              + ", ".join(str(c["seed"]) for c in summary["penetrating_cases"]))
    if summary["failed_cases"]:
        print(f"  failed cases: {summary['failed_cases']}")


VARIANTS = {
    "rate_limit_off": {"torque_rate_limit_nm_per_s": 0.0},
    "whole_sum": {"shaping": "whole_sum"},
}
"""What ``--compare-rate-limit`` runs besides the configured shaping."""


def campaign_variants(settings: RunSettings, compare: bool = False) -> dict[str, RunSettings]:
    """The settings a campaign runs, by name: ``as_configured`` and, with ``compare``,
    every variant of :data:`VARIANTS`."""
    variants = {"as_configured": settings}
    if compare:
        variants.update({name: replace(settings, **changes) for name, changes in VARIANTS.items()})
    return variants


def run_report(seeds, settings: RunSettings, compare: bool = False, stream_path: Path | None = None,
               **campaign) -> dict:
    """Run the cases (and, with ``compare``, every variant of :data:`VARIANTS`) as a
    campaign (:func:`.campaign.run_campaign`, which takes ``campaign``'s keywords:
    ``cluster``, ``in_process``, ``resume``, ``progress_every_s``, ...) streaming to
    ``stream_path`` (default: a temporary file), and aggregate.

    Raises:
        campaign.CampaignError, campaign.CaseFailed: see :func:`.campaign.run_campaign`.
    """
    from . import campaign as campaigns

    started = time.perf_counter()
    seeds = [int(s) for s in seeds]
    variants = campaign_variants(settings, compare)
    with tempfile.TemporaryDirectory(prefix="eac-campaign-") as scratch:
        path = Path(stream_path) if stream_path is not None else Path(scratch) / campaigns.STREAM_FILE
        done = campaigns.run_campaign(seeds, variants, path, **campaign)
    results = done.cases["as_configured"]
    e_max = load_controller_config(settings.resolved_config()).energy_limit_j
    report = {"settings": {**asdict(settings), "config_file": str(settings.resolved_config()), "seeds": seeds,
                           "shove_links": SHOVE_LINKS, "shove_max_force_n": SHOVE_MAX_FORCE_N,
                           "shove_duration_s": SHOVE_DURATION_S, "goal_boxes_m": GOAL_BOXES_M,
                           "rate_limit_nm_per_s": results[0]["rate_limit_nm_per_s"]},
              "aggregate": aggregate(results, e_max), "cases": results}
    if compare:
        report["variants"] = {name: {"settings": changes, "aggregate": aggregate(done.cases[name], e_max),
                                     "cases": done.cases[name]}
                              for name, changes in VARIANTS.items()}
    report["campaign"] = {"where": done.where, "cases_run": done.ran, "cases_resumed": done.resumed,
                          "stream": str(path) if stream_path is not None else None,
                          "package_fingerprint": campaigns.package_fingerprint()}
    report["wall_time_s"] = time.perf_counter() - started
    return report


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=200, help="number of random cases N")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED,
                        help="seed of the first case (the cases use seed, seed+1, ...)")
    parser.add_argument("--seconds", type=float, default=6.0, help="simulated time per case (s)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on the Dask cluster of this scheduler, e.g. tcp://HOST:8786 (default: "
                            "$DASK_SCHEDULER_ADDRESS, else a local cluster)")
    where.add_argument("--workers", type=int, default=None, metavar="W",
                       help="worker processes of the local cluster (default: one per core)")
    where.add_argument("--in-process", action="store_true", help="no Dask: the cases one after the other here")
    parser.add_argument("--resume", action="store_true",
                        help="run only the cases missing from OUTPUT/monte_carlo.cases.jsonl (same settings)")
    parser.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                        help="how long to wait for the scheduler and its first worker (s)")
    parser.add_argument("--progress-every", type=float, default=10.0, metavar="S",
                        help="seconds between progress lines on stderr")
    parser.add_argument("--config", default="", help="controller YAML (default: the packaged iiwa7.yaml)")
    parser.add_argument("--rate-limit", type=float, default=None,
                        help="torque_rate_limit_nm_per_s override (0 = off; default: the config's)")
    parser.add_argument("--shaping", choices=SHAPINGS, default="core",
                        help="core = the ControlLoop's; whole_sum = the rate limit on the whole sum (the old shaping)")
    parser.add_argument("--compare-rate-limit", action="store_true",
                        help="run every case again with the rate limit off and with it on the whole sum")
    parser.add_argument("--delay", type=int, default=1, metavar="D",
                        help="ticks between a command and the plant applying it (0-3 for the stability caps; "
                             "default 1, a real-time loop or FRI); the controller's loop_delay_ticks is set to it")
    parser.add_argument("--encoder-resolution", type=float, default=0.0, metavar="RAD",
                        help="joint encoder resolution (rad); > 0 feeds the controller quantised positions and "
                             "differenced velocities (default 0: exact)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, metavar="SEED",
                        help="run exactly these seeds (e.g. the penetrating cases of a report)")
    parser.add_argument("--replay", type=int, default=None, metavar="SEED", help="run only this seed's case")
    parser.add_argument("--output", default=str(DEFAULT_OUTPUT), help="report directory")
    args = parser.parse_args(argv)
    if args.cases < 1:
        parser.error(f"--cases must be >= 1, got {args.cases}")
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0.0):
        parser.error(f"--connect-timeout must be > 0, got {args.connect_timeout}")
    if not (math.isfinite(args.progress_every) and args.progress_every >= 0.0):
        parser.error(f"--progress-every must be >= 0, got {args.progress_every}")
    if args.replay is not None:
        seeds = [args.replay]
    elif args.seeds:
        seeds = list(args.seeds)
    else:
        seeds = list(range(args.seed, args.seed + args.cases))
    from .campaign import STREAM_FILE, CampaignError, CaseFailed, Cluster

    output = Path(args.output)
    # Ctrl-C and SIGTERM stop the campaign and keep the finished cases, also where the
    # shell started this process with SIGINT ignored (a background job, a CI runner):
    # Python keeps an inherited SIG_IGN instead of raising KeyboardInterrupt
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        settings = RunSettings(seconds=args.seconds, config_file=args.config,
                               torque_rate_limit_nm_per_s=args.rate_limit, shaping=args.shaping,
                               command_delay_ticks=args.delay, encoder_resolution_rad=args.encoder_resolution)
        if args.replay is not None:
            print(json.dumps(run_cases(seeds, settings)[0], indent=2))
            return 0
        for variant in campaign_variants(settings, args.compare_rate_limit).values():
            CaseRunner(variant)   # bad settings fail here, with their ConfigError, before any worker starts
        output.mkdir(parents=True, exist_ok=True)
        campaign = {"in_process": args.in_process, "resume": args.resume, "progress_every_s": args.progress_every}
        if not args.in_process:
            campaign["cluster"] = Cluster(args.scheduler, args.workers, args.connect_timeout)
            with campaign["cluster"]:
                report = run_report(seeds, settings, args.compare_rate_limit, output / STREAM_FILE, **campaign)
        else:
            report = run_report(seeds, settings, args.compare_rate_limit, output / STREAM_FILE, **campaign)
    except (ConfigError, InputError, CampaignError) as exc:
        print(f"safety_monte_carlo: {exc}", file=sys.stderr)
        return 2
    except CaseFailed as exc:
        print(f"safety_monte_carlo: {exc}; the finished cases are in {output / STREAM_FILE} (--resume)",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"safety_monte_carlo: interrupted; the finished cases are in {output / STREAM_FILE} (--resume)",
              file=sys.stderr)
        return 130
    partial = output / "monte_carlo.json.partial"
    partial.write_text(json.dumps(report, indent=1))
    os.replace(partial, output / "monte_carlo.json")
    plot_report(report, output / "monte_carlo.png")
    _print_summary(f"rate limit {report['settings']['rate_limit_nm_per_s']:g} N m/s, shaping {args.shaping}",
                   report["aggregate"])
    for name, variant in report.get("variants", {}).items():
        _print_summary(name, variant["aggregate"])
    print(f"wrote {output / 'monte_carlo.json'} and {output / 'monte_carlo.png'} "
          f"({report['wall_time_s']:.0f} s; cases run: {report['campaign']['cases_run']} on "
          f"{report['campaign']['where']}, {report['campaign']['cases_resumed']} taken from {output / STREAM_FILE})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
