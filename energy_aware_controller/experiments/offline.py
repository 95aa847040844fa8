"""An experiment run in-process, without ROS: the core controller loop on the MuJoCo
simulation, pushes applied directly. Gives the same :class:`RunData` a recorded run
gives; used to design the experiments' numbers and to test the analysis on realistic
data. The runner itself drives the real nodes (:mod:`.runner`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.config import load_controller_config
from ..core.controller import ENERGY_LABELS, EnergyAwareController
from ..core.control_loop import ControlLoop
from ..core.pose import Pose
from ..description import config_path, iiwa7_urdf_path, resolve_urdf
from ..sim.simulation import Simulation
from ..trajectory.pose_trajectory import PoseTrajectory, named_trajectory_path
from .run_data import XYZ, RunData, TimeSeries
from .scenario import Experiment, scaled_trajectory_document


def constraint_labels(controller: EnergyAwareController) -> tuple[str, ...]:
    """The ``~/constraints`` layout: distance:P, sigma:P per constrained point, then
    tau_jla:J, tau_cc:J per joint."""
    used = [pt.name for pt in controller.points
            if any(wall.enabled and pt.name in wall.point_names for wall in controller.walls)]
    labels = [f"{kind}:{name}" for name in used for kind in ("distance", "sigma")]
    labels += [f"{kind}:{joint}" for joint in controller.joint_names for kind in ("tau_jla", "tau_cc")]
    return tuple(labels)


def simulate(experiment: Experiment, params_file: str | Path | None = None,
             record_every_n: int = 2) -> RunData:
    """Run ``experiment`` closed loop in-process for its duration (1 ms steps)."""
    params_file = params_file or config_path("iiwa7.yaml")
    config = load_controller_config(params_file, overrides=experiment.controller_overrides)
    controller = EnergyAwareController(config, urdf_path=resolve_urdf(config.robot_description_file))
    loop = ControlLoop(controller)
    sim = Simulation.from_urdf(iiwa7_urdf_path())
    sim.reset(experiment.initial_positions_rad)
    trajectory: PoseTrajectory | None = None
    if experiment.trajectory:
        document = scaled_trajectory_document(named_trajectory_path(experiment.trajectory), experiment.time_scale)
        trajectory = PoseTrajectory.from_dict(document)
    labels = constraint_labels(controller)
    used_points = [label.split(":", 1)[1] for label in labels if label.startswith("distance:")]
    point_index = {pt.name: i for i, pt in enumerate(controller.points)}
    walls = [w for w in controller.walls if w.enabled]
    from .kinematics import PointKinematics
    kinematics = PointKinematics(config)
    rows: dict[str, list] = {key: [] for key in ("t", "q", "dq", "energy", "flange", "goal", "constraints",
                                                 "jt", "command")}
    wrench_rows: dict[str, list] = {push.link: [] for push in experiment.wrench_pushes}
    steps = int(round(experiment.duration_s / sim.timestep_s))
    for step in range(steps + 1):
        t = sim.time_s
        if trajectory is not None:
            position, quaternion = trajectory.sample(t)
            loop.set_goal(Pose.from_position_quaternion(position, quaternion))
        q, dq = sim.q_rad.copy(), sim.qd_rad_per_s.copy()
        result = loop.step(q, dq, t)
        tick = result.tick
        forces = experiment.external_wrenches(t)
        for link, force in forces.items():
            sim.set_external_wrench(link, force)
        joint_torques = experiment.external_joint_torques(t)
        sim.set_external_joint_torques(joint_torques)
        if step % record_every_n == 0:
            rows["t"].append(t)
            rows["q"].append(q)
            rows["dq"].append(dq)
            rows["energy"].append(tick.energy)
            rows["flange"].append(tick.ee_pose.position_m.copy())
            rows["goal"].append(loop.goal.position_m.copy())
            positions = kinematics.positions_m(q, used_points)[0]
            sigma = {name: 0.0 for name in used_points}
            for contact in tick.wall_contacts:
                sigma[contact.point] = sigma.get(contact.point, 0.0) + contact.sigma
            values = []
            for k, name in enumerate(used_points):
                radius = controller.points[point_index[name]].radius_m
                distances = [w.signed_distance_m(positions[k], radius) for w in walls if name in w.point_names]
                values += [min(distances), sigma[name]]
            for j in range(controller.n_joints):
                values += [tick.joint_limit_torque_nm[j], tick.wall_torque_nm[j]]
            rows["constraints"].append(values)
            rows["jt"].append(joint_torques)
            rows["command"].append(result.torque_nm.copy())
            for link in wrench_rows:
                wrench_rows[link].append(forces.get(link, np.zeros(3)))
        sim.step(result.torque_nm)
    t = np.array(rows["t"])
    names = controller.joint_names
    return RunData(
        joint_names=names,
        joint_positions=TimeSeries(t, np.array(rows["q"]), names),
        joint_velocities=TimeSeries(t, np.array(rows["dq"]), names),
        energy=TimeSeries(t, np.array(rows["energy"]), ENERGY_LABELS),
        flange=TimeSeries(t, np.array(rows["flange"]), XYZ),
        goal=TimeSeries(t, np.array(rows["goal"]), XYZ),
        constraints=TimeSeries(t, np.array(rows["constraints"]), labels),
        wrench_pushes={link: TimeSeries(t, np.array(v), XYZ) for link, v in wrench_rows.items()},
        joint_torque_pushes=TimeSeries(t, np.array(rows["jt"]), names) if experiment.joint_pushes else None,
        source="in-process simulation",
        effort_commands=TimeSeries(t, np.array(rows["command"]), names),
    )
