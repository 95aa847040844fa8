"""Benchmark of the FRI hardware path: bridge turnaround and missed replies at a 1 ms send period,
for FRI 1.15 and 2.7 (framed); with ``--pacing`` also the robot emulator's pacing.

Set-up (all over 127.0.0.1, the product's default parameters):

* ``fri_robot`` (the MuJoCo robot emulator, strict reply deadline: a reply must
  arrive within one send period of the message's ``sendto``, judged on the
  kernel's receive time stamps, as the real robot) sends a monitoring message every
  ``--period-ms``;
* ``fri_bridge`` answers each one from its FRI client process (SCHED_FIFO 40 when
  the machine allows it); the turnaround (``recvfrom`` returned → ``sendto``
  returned, in that process) and the CPU time the loop spent in the same window are
  kept in 1 µs histograms and reported as p50/p99/max in its /diagnostics (whole
  run, start-up included);
* the benchmark's own process plays the controller: a node ``controller`` with
  ``compensate_gravity=true`` answering every ``joint_states`` with g(q) on
  ``effort_commands`` (so the bridge runs its full TORQUE-mode path).

Missed replies = monitoring messages the robot got no timely reply for, counted
over the measuring window (after COMMANDING_ACTIVE is reached). The CPU share of the
bridge's two processes over the window is read from /proc.

Floors, measured in the same run beforehand, at the same scheduling priority as the
bridge's client process:

* a bare Python UDP echo in its own process (same measuring points: recvfrom
  returned → sendto returned) fed the same ~470-byte datagrams at the same period —
  the cost of Python + the socket calls on this machine, without decoding, building
  or ROS;
* a minimal Python FRI client (parse, copy the positions into a prepared command
  with zero torque, send; no checks, no gravity, no ROS) answering the same
  emulator for ``--client-floor-duration-s`` (default: as long as the bridge's
  window): the missed replies and robot-side round trip this machine allows a
  Python client at all.

Targets, per FRI version: the bridge's turnaround p99 ≤ 300 µs, and its missed
replies at most 1.5 × those of the minimal client measured in the same run (the
floor this machine allows a Python client; a floor of 0 allows 0).

The floors run as modules of their own (:mod:`.fri_echo_floor`, :mod:`.fri_minimal_client`).

``--pacing`` (:mod:`.fri_pacing`): the emulator's
send loop at 1 ms in its own process, idle and with two CPU hogs — share of the
slots sent on time (target ≥ 99.5 % with the hogs, judged on the median of
``--pacing-repeats`` rounds that interleave the conditions), lateness and gaps
p99/max — next to a bare Python loop keeping the same grid in each round (the
machine's floor; the emulator's off-time share is also given as a ratio to the
floor's), the CPU time the hypervisor stole, and the slots in which the whole machine
stalled (every CPU's probe late at once; the on-time share is also given over the
slots the machine ran); written to ``bench_results/fri_pacing.json``.

Usage: ``python scripts/bench_fri [--fri-version both|1.15|2.7] [--duration-s 60]
[--floor-duration-s 10] [--client-floor-duration-s 60] [--period-ms 1] [--pacing]
[--pacing-only] [--pacing-duration-s 20] [--pacing-repeats 5]`` (or ``python -m
energy_aware_controller.tools.bench.fri ...``); prints a summary and writes
``bench_results/fri.json``.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from .measuring_process import module_command

REALTIME_PRIORITY = 40  # the bridge's default realtime_priority
TURNAROUND_P99_TARGET_US = 300.0
MISSED_FACTOR = 1.5


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far (all its threads), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure_floor(duration_s: float, period_s: float) -> dict:
    """The bare UDP echo floor (:mod:`.fri_echo_floor`) fed ~470-byte datagrams every ``period_s``
    for ``duration_s``: datagrams sent, replies, and its turnaround p50/p99/max (us)."""
    from .stats import percentile_us

    server = subprocess.Popen(module_command("fri_echo_floor", REALTIME_PRIORITY), stdout=subprocess.PIPE, text=True)
    try:
        port = int(server.stdout.readline())
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        payload = bytes(random.Random(0).getrandbits(8) for _ in range(470))
        sent = replies = 0
        next_s = time.monotonic()
        end_s = next_s + duration_s
        while next_s < end_s:
            sock.sendto(payload, ("127.0.0.1", port))
            sent += 1
            next_s += period_s
            while time.monotonic() < next_s:
                try:
                    sock.recvfrom(2048)
                    replies += 1
                except BlockingIOError:
                    time.sleep(0.0001)
        sock.sendto(b"stop", ("127.0.0.1", port))
        samples = json.loads(server.stdout.readline())
    finally:
        server.wait(timeout=5)
    return {"sent": sent, "replies": replies, "count": len(samples),
            "p50_us": percentile_us(samples, 50), "p99_us": percentile_us(samples, 99),
            "max_us": max(samples) / 1000.0 if samples else float("nan")}


def run_stack(duration_s: float, period_ms: int, busy_poll: bool = False, client: str = "bridge",
              fri_version: str = "1.15") -> dict:
    """The emulator answered by ``client``: "bridge" (fri_bridge) or "minimal" (:mod:`.fri_minimal_client`)."""
    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ...model.robot_model import RobotModel
    from ...description import iiwa7_urdf_path
    from ...fri.gravity import gravity_function
    from ...processes import running_node
    from ...ros_domain import hold_ros_domain
    from .stats import cpu_time_ticks, steal_pct

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    hold_ros_domain()  # a domain no other session of this package holds
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    gravity_nm = gravity_function(RobotModel.from_urdf(iiwa7_urdf_path()))

    rclpy.init()
    node = Node("controller")
    node.declare_parameter("compensate_gravity", True)
    publisher = node.create_publisher(Float64MultiArray, "effort_commands",
                                      QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    diagnostics: dict[str, dict] = {}
    counts = {"joint_states": 0}

    def on_state(msg):
        counts["joint_states"] += 1
        publisher.publish(Float64MultiArray(data=gravity_nm(np.asarray(msg.position)).tolist()))

    def on_diagnostics(msg):
        for status in msg.status:
            key = ("bridge" if status.name.startswith("fri_bridge")
                   else "robot" if status.name.startswith("fri_robot") else None)
            if key:
                diagnostics[key] = {kv.key: kv.value for kv in status.values}

    node.create_subscription(JointState, "joint_states", on_state, 10)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor()
    executor.add_node(node)

    def spin_for(seconds, until=None):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if until is not None and until():
                return True
        return until is None

    bridge_args = ["--ros-args", "-p", "bind_host:=127.0.0.1", "-p", f"port:={port}",
                   "-p", f"fri_version:={fri_version}", "-p", "diagnostics_period_s:=0.2",
                   "-p", f"busy_poll:={str(busy_poll).lower()}",
                   *(["-p", "realtime_priority:=0"] if busy_poll else [])]
    robot_args = ["--ros-args", "-p", f"client_port:={port}", "-p", f"send_period_ms:={period_ms}",
                  "-p", "diagnostics_period_s:=0.2", "-p", f"fri_version:={fri_version}", "-p", "bind_port:=0"]
    minimal = client == "minimal"
    try:
        with contextlib.ExitStack() as stack:
            if minimal:
                answerer = subprocess.Popen(module_command("fri_minimal_client", port, fri_version, REALTIME_PRIORITY),
                                            start_new_session=True)
                stack.callback(lambda: (os.killpg(answerer.pid, signal.SIGKILL), answerer.wait()))
                ready = lambda: diagnostics.get("robot", {}).get("session_state") == "COMMANDING_ACTIVE"  # noqa: E731
            else:
                answerer = stack.enter_context(running_node("fri_bridge", bridge_args))
                ready = lambda: (diagnostics.get("robot", {}).get("session_state") == "COMMANDING_ACTIVE"  # noqa: E731
                                 and diagnostics.get("bridge", {}).get("torque_enabled") == "True")
            robot = stack.enter_context(running_node("fri_robot", robot_args))
            if not spin_for(30.0, ready):
                raise RuntimeError(f"session never reached COMMANDING_ACTIVE with torques enabled: {diagnostics}\n"
                                   f"{'' if minimal else answerer.output()[-2000:]}\n{robot.output()[-2000:]}")
            spin_for(1.0)  # past the start-up
            start_robot = dict(diagnostics["robot"])
            start_bridge = {} if minimal else dict(diagnostics["bridge"])
            pids = [answerer.pid] + ([] if minimal else [int(diagnostics["bridge"]["client_process_pid"])])
            cpu_start = [cpu_seconds(pid) for pid in pids]
            states_start = counts["joint_states"]
            t0 = time.monotonic()
            ticks_start = cpu_time_ticks()
            spin_for(duration_s)
            elapsed = time.monotonic() - t0
            steal = steal_pct(ticks_start, cpu_time_ticks())
            cpu_share = [(cpu_seconds(pid) - start) / elapsed for pid, start in zip(pids, cpu_start)]
            spin_for(1.5)  # one more diagnostics round, with the percentiles (refreshed each second)
            end_robot = dict(diagnostics["robot"])
            end_bridge = {} if minimal else dict(diagnostics["bridge"])
            if not robot.alive() or (not minimal and not answerer.alive()):
                raise RuntimeError("a node died during the run")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()

    def delta(name):
        return int(end_robot[name]) - int(start_robot[name])

    robot_side = {
        "window_s": round(elapsed, 2),
        "cpu_steal_pct": steal,
        "monitoring_sent": delta("monitoring_sent"),
        "timely_replies": delta("timely_replies"),
        "missed_replies": delta("missed_replies"),
        "late_replies": delta("late_replies"),
        "overlay_aborts": delta("overlay_aborts"),
        "robot_round_trip_p50_us": float(end_robot["round_trip_p50_us"]),
        "robot_round_trip_p99_us": float(end_robot["round_trip_p99_us"]),
        "robot_overruns": delta("overruns"),
        "robot_pacing_on_time_pct_whole_run": round(100.0 * float(end_robot["pacing_on_time_share"]), 3),
        "end_session_state": end_robot["session_state"],
    }
    if minimal:
        return dict(robot_side, cpu_share_of_one_core=round(cpu_share[0], 3))
    return {
        **robot_side,
        "turnaround_p50_us": float(end_bridge["turnaround_p50_us"]),
        "turnaround_p99_us": float(end_bridge["turnaround_p99_us"]),
        "turnaround_max_us": float(end_bridge["turnaround_max_us"]),
        "turnaround_cpu_p50_us": float(end_bridge["turnaround_cpu_p50_us"]),
        "turnaround_cpu_p99_us": float(end_bridge["turnaround_cpu_p99_us"]),
        "turnaround_count": int(end_bridge["turnaround_count"]),
        "delivery_p50_us": float(end_bridge["delivery_p50_us"]),
        "delivery_p99_us": float(end_bridge["delivery_p99_us"]),
        "delivery_max_us": float(end_bridge["delivery_max_us"]),
        "bridge_replies_over_period": int(end_bridge["replies_over_period"]) - int(start_bridge["replies_over_period"]),
        "bridge_delivered_late": int(end_bridge["delivered_late"]) - int(start_bridge["delivered_late"]),
        "joint_states_at_controller": counts["joint_states"] - states_start,
        "bridge_bad_datagrams": int(end_bridge["bad_datagrams"]),
        "bridge_stale_skipped": int(end_bridge["stale_skipped"]),
        "bridge_command_timeouts": int(end_bridge["command_timeouts"]),
        "cpu_share_of_one_core": {"fri_bridge node": round(cpu_share[0], 3),
                                  "FRI client process": round(cpu_share[1], 3)},
    }


def verdict(stack: dict, client_floor: dict | None) -> dict:
    """The targets of one version: turnaround p99 <= 300 us, missed <= 1.5 x the minimal client's."""
    allowed = None if client_floor is None else MISSED_FACTOR * client_floor["missed_replies"]
    return {
        "turnaround_p99_us": stack["turnaround_p99_us"],
        "turnaround_p99_ok": stack["turnaround_p99_us"] <= TURNAROUND_P99_TARGET_US,
        "missed_replies": stack["missed_replies"],
        "missed_allowed": allowed,
        "missed_ok": None if allowed is None else stack["missed_replies"] <= allowed,
    }


def main(argv: list[str] | None = None, results_dir: Path = Path("bench_results")) -> int:
    """The command line (``argv``, default ``sys.argv[1:]``); results go to ``results_dir``
    unless ``--output`` / ``--pacing-output`` say otherwise."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fri-version", choices=("both", "1.15", "2.7"), default="both")
    parser.add_argument("--duration-s", type=float, default=60.0, help="measuring window (s), default 60")
    parser.add_argument("--floor-duration-s", type=float, default=10.0, help="UDP echo floor run (s), default 10")
    parser.add_argument("--client-floor-duration-s", type=float, default=None,
                        help="minimal FRI client floor run (s), default: as long as --duration-s; 0 = skip")
    parser.add_argument("--period-ms", type=int, default=1, choices=range(1, 11), help="FRI send period (ms)")
    parser.add_argument("--busy-poll", action="store_true",
                        help="also run with the bridge's busy_poll:=true (one core spinning)")
    parser.add_argument("--pacing", action="store_true", help="also run the emulator pacing benchmark")
    parser.add_argument("--pacing-only", action="store_true", help="only the emulator pacing benchmark")
    parser.add_argument("--pacing-duration-s", type=float, default=20.0, help="window per pacing run (s), default 20")
    parser.add_argument("--pacing-repeats", type=int, default=5,
                        help="rounds of the pacing conditions (floor, each version; idle and 2 hogs), default 5")
    parser.add_argument("--output", type=Path, default=results_dir / "fri.json")
    parser.add_argument("--pacing-output", type=Path, default=results_dir / "fri_pacing.json")
    args = parser.parse_args(argv)
    versions = ["1.15", "2.7"] if args.fri_version == "both" else [args.fri_version]
    if args.client_floor_duration_s is None:  # the same window as the bridge's: the target compares the two
        args.client_floor_duration_s = args.duration_s

    if args.pacing or args.pacing_only:
        from .fri_pacing import run_pacing_bench

        run_pacing_bench(args.pacing_duration_s, args.period_ms, versions, args.pacing_output, args.pacing_repeats,
                         realtime_priority=REALTIME_PRIORITY)
        if args.pacing_only:
            return 0

    print(f"[bench_fri] floor: bare UDP echo for {args.floor_duration_s} s at {args.period_ms} ms", flush=True)
    floor = measure_floor(args.floor_duration_s, args.period_ms / 1000.0)
    per_version = {}
    for version in versions:
        client_floor = None
        if args.client_floor_duration_s > 0:
            print(f"[bench_fri] FRI {version} floor: minimal FRI client for {args.client_floor_duration_s} s",
                  flush=True)
            client_floor = run_stack(args.client_floor_duration_s, args.period_ms, client="minimal",
                                     fri_version=version)
        print(f"[bench_fri] FRI {version} stack: fri_robot -> fri_bridge -> controller for {args.duration_s} s",
              flush=True)
        stack = run_stack(args.duration_s, args.period_ms, fri_version=version)
        busy = None
        if args.busy_poll:
            print(f"[bench_fri] FRI {version} stack again with busy_poll:=true for {args.duration_s} s", flush=True)
            busy = run_stack(args.duration_s, args.period_ms, busy_poll=True, fri_version=version)
        if client_floor is not None and client_floor["window_s"] > 0:
            # the floor ran for a shorter window: its missed replies scaled to the bridge's window
            client_floor["missed_replies_per_bridge_window"] = round(
                client_floor["missed_replies"] * stack["window_s"] / client_floor["window_s"], 1)
        scaled = None if client_floor is None else dict(client_floor,
                                                         missed_replies=client_floor["missed_replies_per_bridge_window"])
        per_version[version] = {"bridge": stack, "bridge_busy_poll": busy, "floor_minimal_client": client_floor,
                                "verdict": verdict(stack, scaled)}
    result = {
        "send_period_ms": args.period_ms,
        "target": {"turnaround_p99_us": TURNAROUND_P99_TARGET_US,
                   "missed_replies": (f"<= {MISSED_FACTOR} x the minimal client's in the same run "
                                      "(scaled to the window)")},
        "versions": per_version,
        "floor_udp_echo": floor,
        "realtime_priority": REALTIME_PRIORITY,
        "machine": {"cpus": os.cpu_count(), "load_average_1_5_15": list(os.getloadavg()),
                    "python": platform.python_version(), "platform": platform.platform()},
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    lines = [f"  floor (bare UDP echo) p50 {floor['p50_us']:.0f} us, p99 {floor['p99_us']:.0f} us, "
             f"max {floor['max_us']:.0f} us"]
    for version, entry in per_version.items():
        stack, client_floor, judged = entry["bridge"], entry["floor_minimal_client"], entry["verdict"]
        lines += [
            f"FRI {version}: bridge turnaround at {args.period_ms} ms over {stack['window_s']} s",
            f"  bridge turnaround p50 {stack['turnaround_p50_us']:.0f} us, p99 {stack['turnaround_p99_us']:.0f} us "
            f"({'ok' if judged['turnaround_p99_ok'] else 'NOT ok'} vs {TURNAROUND_P99_TARGET_US:.0f}), "
            f"max {stack['turnaround_max_us']:.0f} us ({stack['turnaround_count']} replies)",
            f"  ... of which CPU time of the loop p50 {stack['turnaround_cpu_p50_us']:.0f} us, "
            f"p99 {stack['turnaround_cpu_p99_us']:.0f} us",
            f"  robot: {stack['monitoring_sent']} messages, {stack['timely_replies']} timely, "
            f"{stack['missed_replies']} missed, {stack['late_replies']} late, "
            f"{stack['overlay_aborts']} overlay aborts; steal "
            f"{stack['cpu_steal_pct']:.1f} % of the CPU time over the window",
            f"  robot round trip p50 {stack['robot_round_trip_p50_us']:.0f} us, "
            f"p99 {stack['robot_round_trip_p99_us']:.0f} us",
            f"  bridge: {stack['bridge_replies_over_period']} replies sent later than one period after the message "
            f"arrived, {stack['bridge_delivered_late']} of them because the message reached the loop late; delivery "
            f"(kernel time stamp -> loop) p50 {stack['delivery_p50_us']:.0f} us, "
            f"p99 {stack['delivery_p99_us']:.0f} us, max {stack['delivery_max_us']:.0f} us",
            f"  CPU: FRI client process {100 * stack['cpu_share_of_one_core']['FRI client process']:.0f} %, "
            f"fri_bridge node {100 * stack['cpu_share_of_one_core']['fri_bridge node']:.0f} % of one core",
        ]
        if client_floor is not None:
            lines.append(f"  floor (minimal FRI client): {client_floor['missed_replies']} missed of "
                         f"{client_floor['monitoring_sent']} in {client_floor['window_s']} s "
                         f"({client_floor['missed_replies_per_bridge_window']} per bridge window; the bridge may miss "
                         f"{judged['missed_allowed']:.1f}: {'ok' if judged['missed_ok'] else 'NOT ok'}), robot round "
                         f"trip p50 {client_floor['robot_round_trip_p50_us']:.0f} us, "
                         f"p99 {client_floor['robot_round_trip_p99_us']:.0f} us; "
                         f"steal {client_floor['cpu_steal_pct']:.1f} %")
        if entry["bridge_busy_poll"] is not None:
            busy = entry["bridge_busy_poll"]
            lines.append(f"  busy_poll: turnaround p50 {busy['turnaround_p50_us']:.0f} us, p99 "
                         f"{busy['turnaround_p99_us']:.0f} us, {busy['missed_replies']} missed of "
                         f"{busy['monitoring_sent']}")
    lines.append(f"  load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cpus; written to {args.output}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
