"""Headless demo of the control core on the iiwa 7 (no ROS needed).

Loads the Table I configuration, places the arm in a bent pose, asks for a goal 0.2 m
to the side and prints the torque of every term and the energy quantities of
docs/design.md §1; then closes the loop for a few simulated seconds in MuJoCo and prints how
the flange approached the goal while the stored energy stayed at or below E_max.

    ros2 run energy_aware_controller demo      (or: python -m energy_aware_controller.tools.demo)
"""
from __future__ import annotations

import argparse

import numpy as np

from ..control.controller import ENERGY_LABELS, EnergyAwareController
from ..model.pose import Pose
from ..config.controller_config import load_controller_config
from ..description import config_path, iiwa7_urdf_path, resolve_urdf

START_RAD = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])


def _row(name: str, values: np.ndarray) -> str:
    return f"  {name:<26}" + " ".join(f"{v:8.3f}" for v in values)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(config_path("iiwa7.yaml")))
    parser.add_argument("--offset", type=float, nargs=3, default=[0.0, 0.2, 0.0],
                        help="goal offset from the start flange position, base frame (m)")
    parser.add_argument("--seconds", type=float, default=6.0, help="closed-loop simulation time (s)")
    args = parser.parse_args(argv)

    config = load_controller_config(args.config)
    controller = EnergyAwareController(config, urdf_path=resolve_urdf(config.robot_description_file))
    start = controller.ee_pose(START_RAD)
    goal = Pose(start.position_m + np.asarray(args.offset), start.rotation)
    tick = controller.compute(START_RAD, np.zeros(controller.n_joints), goal)
    print(f"iiwa 7, flange at {np.round(start.position_m, 3).tolist()} m, "
          f"goal {np.round(goal.position_m, 3).tolist()} m")
    print("  joint torques (N m)          " + " ".join(f"{n:>8}" for n in controller.joint_names))
    for name, values in (("tau_Motion (lambda-scaled)", tick.motion_torque_nm),
                         ("tau_Damping", tick.damping_torque_nm), ("tau_CC (walls)", tick.wall_torque_nm),
                         ("tau_JLA", tick.joint_limit_torque_nm), ("Coriolis", tick.coriolis_torque_nm),
                         ("gravity g(q)", tick.gravity_torque_nm), ("command (saturated)", tick.torque_nm)):
        print(_row(name, values))
    print("  energy: " + ", ".join(f"{label} = {value:.4g}" for label, value in zip(ENERGY_LABELS, tick.energy)))
    print(f"  stored energy T + lambda U = {tick.stored_energy_j:.4f} J (E_max {tick.e_max_j} J)")

    if args.seconds > 0:
        from ..sim.closed_loop import ClosedLoop
        from ..sim.plant_stepper import PlantStepper
        from ..sim.simulation import Simulation
        sim = Simulation.from_urdf(iiwa7_urdf_path())
        # the bare controller closes the loop (no goal filter, stiffness ramp or rate limit)
        closed = ClosedLoop(lambda q, dq, time_s: controller.compute(q, dq, goal), PlantStepper(sim))
        closed.reset(START_RAD)
        steps = int(args.seconds / sim.timestep_s)
        max_stored = 0.0
        for step in range(steps + 1):
            done = closed.step()
            tick = done.control
            max_stored = max(max_stored, tick.stored_energy_j)
            if step % int(1.0 / sim.timestep_s) == 0:
                error = np.linalg.norm(tick.ee_pose.position_m - goal.position_m)
                print(f"  t = {done.time_s:4.1f} s  |flange - goal| = {1000 * error:6.1f} mm  "
                      f"lambda = {tick.lam:.3f}  beta = {tick.beta:6.2f}  T + lambda U = {tick.stored_energy_j:.3f} J")
        print(f"  largest stored energy {max_stored:.4f} J (E_max {controller.config.energy_limit_j} J)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
