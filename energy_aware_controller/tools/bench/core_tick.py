"""Per-tick time of the control core on the iiwa 7 (issue: median ≤ 100 µs, p99 ≤ 250 µs).

The tick is one call of ``EnergyAwareController.compute`` (one compiled call of
:mod:`...control.tick_kernel`: the chain dynamics, eq. 2 and the torque shaping); the
control loop's step around it is reported too, and the same tick with
``dynamics="pinocchio"`` (pinocchio's terms read through Python, then the kernel).
Configuration: Table I with walls C1–C3 acting on the origins of links 2–7 and joint
limit avoidance on. Ticks cycle through recorded-like states: a slow motion near the
walls (fields active part of the time) so that both the free and the constrained
paths are timed. The floor is pinocchio's ``computeAllTerms`` alone on the same model,
timed interleaved with the ticks in the same run; the JSON reports both and their ratio.

    python -m energy_aware_controller.tools.bench.core_tick [--repetitions N] [--output FILE]
"""
from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

from ...control.control_loop import ControlLoop
from ...control.controller import EnergyAwareController
from ...model.pose import Pose
from ...description import config_path, resolve_urdf
from .stats import machine_info, summarize_us, time_calls, write_json

LINK_POINTS = ["link_2", "link_3", "link_4", "link_5", "link_6", "link_7"]


def build_controller() -> EnergyAwareController:
    overrides = {"points.names": LINK_POINTS}
    for point in LINK_POINTS:
        overrides[f"points.{point}.link"] = point
    for wall in ("C1", "C2", "C3"):
        overrides[f"walls.{wall}.points"] = LINK_POINTS
    from ...config.controller_config import read_parameter_file
    values = {k: v for k, v in read_parameter_file(config_path("iiwa7.yaml")).items()
              if not k.startswith("points.")}
    values.update(overrides)
    urdf = resolve_urdf(values.get("robot_description_file", ""))
    return EnergyAwareController.from_parameters(values, urdf_path=urdf)


def states(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """A sweep from a clear pose towards C1 and back (walls active for part of it)."""
    clear = np.array([0.0, -0.2, 0.0, -1.8, 0.0, 1.5, 0.0])
    near = np.array([0.1, 0.45, 0.0, -1.3, 0.0, 1.1, 0.2])
    phase = 0.5 - 0.5 * np.cos(np.linspace(0.0, 2.0 * np.pi, n))
    return [(clear + s * (near - clear), 0.3 * (near - clear) * np.sin(2 * np.pi * s)) for s in phase]


def run(repetitions: int) -> dict:
    controller = build_controller()
    model = controller.robot.model
    data = model.createData()
    sweep = states(512)
    ee = controller.ee_pose(sweep[0][0])
    goal = Pose(ee.position_m + np.array([0.25, 0.1, 0.05]), ee.rotation)
    active = sum(bool(controller.compute(q, dq, goal).wall_contacts) for q, dq in sweep)
    index = [0]

    def tick():
        q, dq = sweep[index[0] & 511]
        index[0] += 1
        controller.compute(q, dq, goal)

    loop = ControlLoop(controller)
    loop.set_goal(goal)
    clock = [0.0]

    def loop_step():
        q, dq = sweep[index[0] & 511]
        index[0] += 1
        clock[0] += 0.001
        loop.step(q, dq, clock[0])

    oracle = EnergyAwareController(controller.config, dynamics="pinocchio",
                                   urdf_path=resolve_urdf(controller.config.robot_description_file))

    def pinocchio_tick():
        q, dq = sweep[index[0] & 511]
        index[0] += 1
        oracle.compute(q, dq, goal)

    def floor():
        q, dq = sweep[index[0] & 511]
        index[0] += 1
        pin.computeAllTerms(model, data, q, dq)

    tick_samples, loop_samples, pinocchio_samples, floor_samples = [], [], [], []
    rounds = 20
    for _ in range(rounds):  # interleaved so machine noise hits all alike
        tick_samples += time_calls(tick, repetitions // rounds, warmup=50)
        loop_samples += time_calls(loop_step, repetitions // rounds, warmup=50)
        pinocchio_samples += time_calls(pinocchio_tick, repetitions // rounds, warmup=50)
        floor_samples += time_calls(floor, repetitions // rounds, warmup=50)
    result = {
        "benchmark": "core_tick",
        "configuration": "iiwa7 Table I, walls C1-C3 on links 2-7, joint limit avoidance on",
        "fraction_of_ticks_with_active_wall_field": active / len(sweep),
        "tick": summarize_us(tick_samples),
        "control_loop_step": summarize_us(loop_samples),
        "tick_with_pinocchio_dynamics": summarize_us(pinocchio_samples),
        "floor_computeAllTerms": summarize_us(floor_samples),
        "targets_us": {"median": 100.0, "p99": 250.0},
        "machine": machine_info(),
    }
    result["ratio_median_to_floor"] = result["tick"]["median_us"] / result["floor_computeAllTerms"]["median_us"]
    result["meets_targets"] = bool(result["tick"]["median_us"] <= 100.0 and result["tick"]["p99_us"] <= 250.0)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=20000)
    parser.add_argument("--output", default="bench_results/core_tick.json")
    args = parser.parse_args(argv)
    result = run(args.repetitions)
    t, f = result["tick"], result["floor_computeAllTerms"]
    print(f"core tick   median {t['median_us']:7.1f} us   p99 {t['p99_us']:7.1f} us   (n={t['samples']})")
    s = result["control_loop_step"]
    print(f"loop step   median {s['median_us']:7.1f} us   p99 {s['p99_us']:7.1f} us   (the tick plus goal, ramp, "
          "rate limit and saturation of ControlLoop.step)")
    p = result["tick_with_pinocchio_dynamics"]
    print(f"tick, pinocchio's dynamics   median {p['median_us']:7.1f} us   p99 {p['p99_us']:7.1f} us")
    print(f"floor (computeAllTerms) median {f['median_us']:5.1f} us   p99 {f['p99_us']:7.1f} us")
    print(f"ratio tick/floor (median) {result['ratio_median_to_floor']:.1f}; wall field active in "
          f"{100 * result['fraction_of_ticks_with_active_wall_field']:.0f} % of ticks; "
          f"targets median <= 100 us, p99 <= 250 us: {'met' if result['meets_targets'] else 'NOT met'}")
    path = write_json(args.output, result)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
