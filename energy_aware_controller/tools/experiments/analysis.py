"""One run of one experiment → its criteria and figures (no ROS, no processes).

Ties :mod:`.criteria` and :mod:`.figures` to the experiment's controller configuration
(walls, points, joint limits), for the runner and the plot command alike.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...config.controller_config import load_controller_config
from ...description import config_path
from . import figures
from .criteria import Criterion, evaluate, passed
from .kinematics import PointKinematics
from .run_data import RunData
from .scenario import Experiment

FIG6_POINTS = ("link_4", "link_6", "link_7")
FIG7_JOINTS = ("A2", "A4", "A6")


@dataclass
class ExperimentResult:
    experiment: Experiment
    criteria: list[Criterion]
    figures: list[Path]
    recording: str

    @property
    def passed(self) -> bool:
        return passed(self.criteria)


def analyse(run: RunData, experiment: Experiment, output_dir: Path,
            params_file: str | Path | None = None) -> ExperimentResult:
    """Criteria and figures of ``run``; figures go to ``output_dir``."""
    config = load_controller_config(params_file or config_path("iiwa7.yaml"),
                                    overrides=experiment.controller_overrides)
    walls = [w for w in config.walls if w.enabled]
    # every constrained point (those an enabled wall acts on) and every joint is judged
    constrained = list(experiment.criteria.points)
    constrained += [p.name for p in config.points
                    if p.name not in constrained and any(p.name in w.point_names for w in walls)]
    activation = {}
    for point in constrained:
        acting = [w.activation_distance_m for w in walls if point in w.point_names]
        activation[point] = min(acting) if acting else 0.05
    lower = dict(zip(config.joint_names, _limits(config)[0]))
    upper = dict(zip(config.joint_names, _limits(config)[1]))
    joint_activation = float(np.min(config.joint_limits.activation_distance_rad))
    distances = _point_distances(run, config, walls, constrained)
    criteria = evaluate(run, experiment, activation, lower, upper, joint_activation, distances)
    t0 = run.start_s
    window = experiment.push_window_s
    window = (window[0] - 0.0, window[1]) if window else None
    out: list[Path] = []
    prefix = f"exp{experiment.number}"
    title = f"Experiment {experiment.number}: {experiment.title}"
    if experiment.number == 1:
        planes = {}
        for wall in walls:
            axis = int(np.argmax(np.abs(wall.axes[2])))
            planes["xyz"[axis]] = float(wall.center_m[axis])
        out.append(figures.flange_vs_desired(run, planes, output_dir / f"{prefix}_fig3_flange.png", t0,
                                             title + " (Fig. 3)"))
        out.append(figures.energy(run, output_dir / f"{prefix}_fig4_energy.png", t0, title + " (Fig. 4)"))
    if experiment.number == 2:
        c3 = next((w for w in walls if w.name == "C3"), None)
        names = [n for n in FIG6_POINTS if n in {p.name for p in config.points}]
        kinematics = PointKinematics(config)
        q = run.joint_positions
        step = max(1, len(q) // 4000)
        z = kinematics.positions_m(q.values[::step], names)[:, :, 2]
        sigmas = {n: run.constraints.column(f"sigma:{n}") for n in names if run.constraints.has(f"sigma:{n}")}
        wall_z = float(c3.center_m[2]) if c3 else 0.1
        out.append(figures.links_vs_wall(q.time_s[::step] - t0, {n: z[:, k] for k, n in enumerate(names)},
                                         run.constraints.time_s - t0, sigmas, wall_z,
                                         c3.activation_distance_m if c3 else 0.05,
                                         output_dir / f"{prefix}_fig6_links.png",
                                         _shift(window, t0, experiment), title + " (Fig. 6)"))
        out.append(figures.energy(run, output_dir / f"{prefix}_energy.png", t0, title + ": energy"))
    if experiment.number == 3:
        q = run.joint_positions
        torques = {j: run.constraints.column(f"tau_jla:{j}") for j in FIG7_JOINTS
                   if run.constraints.has(f"tau_jla:{j}")}
        out.append(figures.joints_and_torques(q.time_s - t0, {j: q.column(j) for j in FIG7_JOINTS},
                                              {j: (lower[j], upper[j]) for j in FIG7_JOINTS}, joint_activation,
                                              run.constraints.time_s - t0, torques,
                                              output_dir / f"{prefix}_fig7_joints.png",
                                              _shift(window, t0, experiment), title + " (Fig. 7)"))
        out.append(figures.energy(run, output_dir / f"{prefix}_energy.png", t0, title + ": energy"))
    return ExperimentResult(experiment, criteria, out, run.source)


def _point_distances(run, config, walls, points):
    """Per point: one (joint-state times, signed distance) per wall acting on it."""
    points = [p for p in points if any(p in w.point_names for w in walls)]
    if not points or not len(run.joint_positions):
        return {}
    radius = {p.name: p.radius_m for p in config.points}
    positions = PointKinematics(config).positions_m(run.joint_positions.values, points)
    out = {}
    for k, name in enumerate(points):
        acting = [w for w in walls if name in w.point_names]
        out[name] = [(run.joint_positions.time_s,
                      np.array([w.signed_distance_m(x, radius[name]) for x in positions[:, k]])) for w in acting]
    return out


def _shift(window, t0, experiment):
    """Push times are relative to the experiment start, which the runner aligns with
    the recording's first joint state; nothing to shift beyond that."""
    return window


def _limits(config):
    from ...model.robot_model import RobotModel
    from ...description import resolve_urdf
    robot = RobotModel.from_urdf(resolve_urdf(config.robot_description_file), config.locked_joints)
    jl = config.joint_limits
    lower = np.asarray(jl.lower_rad, dtype=float) if jl.lower_rad else robot.limits.lower_rad
    upper = np.asarray(jl.upper_rad, dtype=float) if jl.upper_rad else robot.limits.upper_rad
    return lower, upper
