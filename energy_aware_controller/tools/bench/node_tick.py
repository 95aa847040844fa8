"""Per-tick CPU of the nodes' ROS side, without the control core and the physics.

The closed-loop benchmark's wall-clock numbers move with whatever else runs on the
machine; this one counts CPU time of the calling thread (``time.thread_time``) over
thousands of ticks, in-process:

* **controller**: ``ControllerNode._on_joint_states`` fed serialized joint states (what
  its raw subscription hands it), minus the time inside ``ControlLoop.step`` (the core);
* **sim**: ``SimNode._on_command`` in lockstep (command → step → joint_states and
  /clock), minus the time inside ``Simulation.step`` (MuJoCo).

Each is measured twice: with nobody listening, and with a subscriber process on what the
other node of the loop subscribes to (``effort_commands``; ``joint_states`` and
``/clock``), since a publish that wakes another process costs more. The executor's own
work per message (taking it, dispatching the callback) is not in these numbers; the
closed-loop benchmark's CPU per state includes it.

    python -m energy_aware_controller.tools.bench.node_tick [--ticks 4000] [--output FILE]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

import numpy as np

from ...ros_domain import hold_ros_domain
from .stats import machine_info, write_json

def _listener(topics: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "energy_aware_controller.tools.bench.topic_listener", *topics],
                            start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _stop(process: subprocess.Popen) -> None:
    try:
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=10)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def _spin_until(executor, predicate, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not predicate():
        executor.spin_once(timeout_sec=0.05)
    return predicate()


class _Excluded:
    """Wraps ``owner.name`` to add up the thread time spent inside it."""

    def __init__(self, owner, name: str):
        self.owner, self.name, self.inner = owner, name, getattr(owner, name)
        self.ns = 0

        def timed(*args):
            start = time.thread_time_ns()
            try:
                return self.inner(*args)
            finally:
                self.ns += time.thread_time_ns() - start
        setattr(owner, name, timed)


def _measure(handle, inputs, excluded: _Excluded, rounds: int = 5, reset=lambda: None) -> dict:
    """Median over ``rounds`` of (thread time per call outside ``excluded``, inside it), us."""
    for raw in inputs[:200]:  # warm-up
        handle(raw)
    outside, inside = [], []
    for _ in range(rounds):
        reset()
        excluded.ns = 0
        start = time.thread_time_ns()
        for raw in inputs[200:]:
            handle(raw)
        total = time.thread_time_ns() - start
        n = len(inputs) - 200
        outside.append((total - excluded.ns) / n / 1e3)
        inside.append(excluded.ns / n / 1e3)
    return {"node_us": float(np.median(outside)), "node_min_us": float(np.min(outside)),
            f"{excluded.name}_us": float(np.median(inside))}


def controller_ticks(ticks: int, listen: bool) -> dict:
    import rclpy
    from rclpy.experimental import EventsExecutor

    from ...description import config_path
    from ...nodes.controller_node import ControllerNode
    from ...model.iiwa7 import IIWA7_START_POSE_RAD
    from ...ros_wire.per_tick_messages import JointStateWriter

    rclpy.init(args=["--ros-args", "--params-file", str(config_path("iiwa7.yaml")), "-p", "watchdog_timeout_s:=10.0"])
    node = ControllerNode()
    executor = EventsExecutor()
    executor.add_node(node)
    listener = _listener(["effort_commands"]) if listen else None
    try:
        if listener is not None and not _spin_until(executor, lambda: node._effort_pub.get_subscription_count(), 20):
            raise RuntimeError("the listener did not subscribe")
        writer = JointStateWriter([f"A{i}" for i in range(1, 8)])
        q0, k = np.array(IIWA7_START_POSE_RAD), np.arange(7)
        inputs = [writer.serialize(10 + i // 1000, (i % 1000) * 1_000_000, q0 + 0.01 * np.sin(i * 0.01 + k),
                                   0.01 * np.cos(i * 0.01 + k), np.zeros(7)) for i in range(ticks)]
        loop = node._loop

        def reset():
            loop.deactivate()  # the next state re-activates: stamps may start over
            loop._last_time_s = None
        return _measure(node._on_joint_states, inputs, _Excluded(loop, "step"), reset=reset)
    finally:
        _tear_down(node, executor, listener)


def _tear_down(node, executor, listener) -> None:
    import rclpy

    if listener is not None:
        _stop(listener)
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()


def sim_steps(ticks: int, listen: bool) -> dict:
    import rclpy
    from rclpy.experimental import EventsExecutor

    from ...model.robot_model import RobotModel
    from ...description import iiwa7_urdf_path
    from ...ros_wire.per_tick_messages import Float64ArrayWriter
    from ...nodes.sim_node import SimNode

    rclpy.init(args=["--ros-args", "-p", "clock_mode:=lockstep", "-p", "lockstep_timeout_s:=60.0",
                     "-p", "command_timeout_s:=60.0"])
    node = SimNode()
    executor = EventsExecutor()
    executor.add_node(node)
    listener = _listener(["joint_states", "/clock"]) if listen else None
    try:
        if listener is not None and not _spin_until(
                executor, lambda: node._state_pub.get_subscription_count() and node._clock_subscribers, 20):
            raise RuntimeError("the listener did not subscribe")
        gravity = RobotModel.from_urdf(iiwa7_urdf_path()).gravity_torque_nm(np.array(node.config.initial_positions_rad))
        writer = Float64ArrayWriter(7)
        inputs = [writer.serialize(gravity + 0.5 * np.sin(i * 0.01 + np.arange(7))) for i in range(ticks)]
        return _measure(node._on_command, inputs, _Excluded(node.sim, "step"))
    finally:
        _tear_down(node, executor, listener)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=4000)
    parser.add_argument("--output", default="bench_results/node_tick.json")
    args = parser.parse_args(argv)
    hold_ros_domain()  # a domain no other session of this package holds, localhost discovery
    result = {"benchmark": "node_tick", "ticks": args.ticks}
    for name, run in (("controller", controller_ticks), ("sim", sim_steps)):
        for listen in (False, True):
            key = f"{name}_{'with_listener' if listen else 'alone'}"
            result[key] = run(args.ticks, listen)
            excluded = "ControlLoop.step (core)" if name == "controller" else "Simulation.step (MuJoCo)"
            inner = next(v for k, v in result[key].items() if k not in ("node_us", "node_min_us"))
            print(f"{name} {'with a listener' if listen else 'alone'}: node side {result[key]['node_us']:.1f} us "
                  f"per tick (min {result[key]['node_min_us']:.1f}); {excluded} {inner:.1f} us", flush=True)
    result["machine"] = machine_info()
    print(f"wrote {write_json(args.output, result)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
