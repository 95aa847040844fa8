"""Benchmark: do short-lived ROS processes beside the real-time loop stall it?

Set-up: ``sim`` (``clock_mode:=realtime``, a state every 2 ms, as ``sim.launch.xml``
starts it) and ``controller`` (config/iiwa7.yaml, ``loop_period_s`` 0.002,
``loop_delay_ticks`` 2), each its own process. The sim logs the wall time of every
state it publishes and every command it receives (its ``latency_log_file``), on the
machine's monotonic clock, which this script reads too.

Stall detector: a gap between two consecutive published states (the sim was held up)
or between two consecutive commands received (the loop was held up: the sim or the
controller) longer than 50 ms, and longer than 200 ms (the states come every 2 ms);
and the loop's gaps of 320–360 ms, the signature of Fast DDS's shared-memory port
check (a third of its 1000 ms timeout), which a loaded machine's own stalls rarely hit.
Each gap is counted in the period in which it ends; the command timeouts (the sim's
"brakes engaged") and watchdog stops (the controller's "stopped commanding") are
counted from the nodes' own log lines by their time stamps.

Periods: blocks of ``--block`` calls of one kind (each call a new process, started
when the previous one ended, ``--pause-s`` apart) alternate with control blocks of the
same length without calls, kinds in turn, so that load from other work on the machine
falls on both alike. Counts are given per 100 calls, the control's per the time 100
calls took.

Kinds of call (each a fresh ``python`` process, environment as this script's):

* ``python``: imports rclpy and a message package and spins on the CPU for as long as
  a call with a node stays up, no DDS participant (the CPU cost alone);
* ``node``: ``rclpy.init``, one node, spun for 0.3 s, destroyed (a new participant
  joining and leaving);
* ``subscriber``: as ``node``, plus a reliable subscription to ``joint_states``
  (a new reader our publisher matches);
* ``service``: as ``node``, plus a ``get_parameters`` call to the controller;
* ``late-subscriber``, ``late-service``: the same, but the reader or client comes
  1.5 s after the node (as in a CLI call, which first waits for discovery);
* ``ros2-topic-list``, ``ros2-echo`` (``topic echo --once joint_states``),
  ``ros2-param-get`` (``param get /controller energy_limit_j``): the ROS 2 CLI, as
  ``--ros2`` runs it (default ``ros2`` from PATH; skipped when there is none), with
  ``--no-daemon`` (a daemon would outlive the benchmark).

``--node-env KEY=VALUE`` sets a variable for the sim and controller only (e.g.
``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``), ``--call-env KEY=VALUE`` for the calls only.

The whole run is made once per ``--transports`` entry (the nodes' ``EAC_DDS_TRANSPORT``:
``udp``, the package's choice, and ``default``, Fast DDS's shared memory), each with
its own sim and controller.

Usage: ``python scripts/bench_stall [--kinds node,late-subscriber,...] [--calls 40] [--block 10]
[--pause-s 0.5] [--transports udp,default] [--ros2 CMD] [--node-env K=V] [--call-env K=V]
[--output FILE]``; prints a table per transport and writes ``bench_results/cli_stall.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ...description import config_path
from ...processes import Children
from ...ros_domain import hold_ros_domain
from .cli_stall_call import KINDS as CALL_KINDS
from .stats import cpu_time_ticks, machine_info, steal_pct, write_json

THRESHOLDS_S = (0.05, 0.2)
# the stall of Fast DDS's shared-memory port check: a third of its 1000 ms default timeout
PORT_CHECK_BAND_S = (0.32, 0.36)
UP_S = 0.3  # how long a call's node stays up after its work
LATE_S = 1.5  # late kinds: how long the node is up before its reader or client appears

_ROS2 = {
    "ros2-topic-list": ["topic", "list", "--no-daemon"],
    "ros2-echo": ["topic", "echo", "--once", "--no-daemon", "joint_states", "sensor_msgs/msg/JointState"],
    "ros2-param-get": ["param", "get", "--no-daemon", "--timeout", "5", "/controller", "energy_limit_j"],
}
KINDS = (*CALL_KINDS, *_ROS2)


def call_command(kind: str, ros2: list[str]) -> list[str]:
    if kind in _ROS2:
        return [*ros2, *_ROS2[kind]]
    return [sys.executable, "-m", "energy_aware_controller.tools.bench.cli_stall_call", kind, str(UP_S), str(LATE_S)]


def parse_env(items: list[str]) -> dict:
    result = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"expected KEY=VALUE, got {item!r}")
        result[key] = value
    return result


_LOG_TIME = re.compile(r"\[(\d+\.\d+)\] \[(\w+)\]: (.*)")


def log_events(text: str, needle: str) -> list[float]:
    """System times (s) of the log lines containing ``needle``."""
    return [float(m.group(1)) for m in map(_LOG_TIME.search, text.splitlines()) if m and needle in m.group(3)]


def gaps_ending_in(times: np.ndarray, start: float, end: float) -> np.ndarray:
    """The gaps between consecutive ``times`` whose later time lies in [start, end)."""
    if times.size < 2:
        return np.zeros(0)
    later = times[1:]
    mask = (later >= start) & (later < end)
    return (later - times[:-1])[mask]


def count(events, start: float, end: float) -> int:
    return int(sum(start <= t < end for t in events))


def run(args) -> dict:
    work = Path(tempfile.mkdtemp(prefix="bench_stall_"))
    log_path = work / "latency.json"
    node_env = parse_env(args.node_env)
    call_env = dict(os.environ, **parse_env(args.call_env))
    ros2 = shlex.split(args.ros2)
    kinds = [k for k in args.kinds.split(",") if k]
    for kind in kinds:
        if kind not in KINDS:
            raise SystemExit(f"unknown kind {kind!r}; one of {', '.join(KINDS)}")
    if any(k in _ROS2 for k in kinds) and shutil.which(ros2[0]) is None:
        print(f"no {ros2[0]!r}: skipping the ros2 CLI kinds", file=sys.stderr)
        kinds = [k for k in kinds if k not in _ROS2]
    saved = {k: os.environ.get(k) for k in node_env}
    os.environ.update(node_env)  # inherited by the nodes started below
    periods = []  # (kind or "control", start perf, end perf, start wall, end wall, calls, failures)
    try:
        with Children(work) as children:
            sim = children.start("sim", ["--ros-args", "-p", "clock_mode:=realtime", "-p", "publish_every_n_steps:=2",
                                         "-p", f"latency_log_file:={log_path}"])
            controller = children.start("controller", [
                "--ros-args", "--params-file", str(config_path("iiwa7.yaml")), "-p", "loop_period_s:=0.002",
                "-p", "loop_delay_ticks:=2"])
            for name, value in saved.items():  # the calls get this script's environment
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value
            if not controller.wait_for_output("active: holding", 120.0):
                raise RuntimeError(f"the controller never ticked:\n{controller.output()[-3000:]}")
            time.sleep(args.warmup_s)
            ticks_start = cpu_time_ticks()
            remaining = {kind: args.calls for kind in kinds}
            while any(remaining.values()):
                for kind in kinds:
                    if not remaining[kind]:
                        continue
                    n = min(args.block, remaining[kind])
                    remaining[kind] -= n
                    start, wall = time.perf_counter(), time.time()
                    failures = []
                    for _ in range(n):
                        done = subprocess.run(call_command(kind, ros2), env=call_env, capture_output=True,
                                              text=True, timeout=60)
                        if done.returncode != 0:
                            failures.append((done.stdout + done.stderr)[-300:])
                        time.sleep(args.pause_s)
                    end, wall_end = time.perf_counter(), time.time()
                    periods.append((kind, start, end, wall, wall_end, n, failures))
                    print(f"  {kind}: {n} calls in {end - start:.1f} s, {len(failures)} failed; "
                          f"{sum(remaining.values())} calls to go", file=sys.stderr, flush=True)
                    start, wall = time.perf_counter(), time.time()
                    time.sleep(end - periods[-1][1])
                    periods.append(("control", start, time.perf_counter(), wall, time.time(), 0, []))
            steal = steal_pct(ticks_start, cpu_time_ticks())
            children.stop_together(controller, sim)
            sim_log, controller_log = sim.output(), controller.output()
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
    latency = json.loads(log_path.read_text())
    states, commands = np.asarray(latency["states"]), np.asarray(latency["commands"])
    transport = next((line.split("]: ", 1)[1] for line in sim_log.splitlines() if "DDS transport:" in line), "?")
    timeouts = log_events(sim_log, "brakes engaged")
    watchdog = log_events(controller_log, "stopped commanding")
    result = summarize(periods, states, commands, timeouts, watchdog, kinds, steal)
    result["node_transport"] = transport
    return result


def summarize(periods, states, commands, timeouts, watchdog, kinds, steal) -> dict:
    per_kind = {}
    durations = {}
    for kind in [*kinds, "control"]:
        rows = [p for p in periods if p[0] == kind]
        seconds = sum(p[2] - p[1] for p in rows)
        calls = sum(p[5] for p in rows)
        durations[kind] = seconds
        state_gaps = np.concatenate([gaps_ending_in(states, p[1], p[2]) for p in rows] or [np.zeros(0)])
        command_gaps = np.concatenate([gaps_ending_in(commands, p[1], p[2]) for p in rows] or [np.zeros(0)])
        per_kind[kind] = {
            "seconds": seconds, "calls": calls,
            "failed_calls": sum(len(p[6]) for p in rows),
            "first_failure": next((f[0] for p in rows for f in [p[6]] if f), ""),
            "sim_stalls_over_50ms": int(np.sum(state_gaps > THRESHOLDS_S[0])),
            "sim_stalls_over_200ms": int(np.sum(state_gaps > THRESHOLDS_S[1])),
            "loop_stalls_over_50ms": int(np.sum(command_gaps > THRESHOLDS_S[0])),
            "loop_stalls_over_200ms": int(np.sum(command_gaps > THRESHOLDS_S[1])),
            "loop_stalls_320_360ms": int(np.sum((command_gaps >= PORT_CHECK_BAND_S[0])
                                                & (command_gaps <= PORT_CHECK_BAND_S[1]))),
            "max_state_gap_ms": 1000 * float(state_gaps.max()) if state_gaps.size else float("nan"),
            "max_command_gap_ms": 1000 * float(command_gaps.max()) if command_gaps.size else float("nan"),
            "command_timeouts": sum(count(timeouts, p[3], p[4]) for p in rows),
            "watchdog_stops": sum(count(watchdog, p[3], p[4]) for p in rows),
        }
    seconds_per_call = (sum(durations[k] for k in kinds) / max(1, sum(per_kind[k]["calls"] for k in kinds)))
    for row in per_kind.values():
        # per 100 calls; the control per the time 100 calls took
        scale = 100.0 / row["calls"] if row["calls"] else (100.0 * seconds_per_call / row["seconds"]
                                                             if row["seconds"] else float("nan"))
        row["per_100_calls"] = {key: round(row[key] * scale, 1) for key in (
            "sim_stalls_over_50ms", "sim_stalls_over_200ms", "loop_stalls_over_50ms", "loop_stalls_over_200ms",
            "loop_stalls_320_360ms", "command_timeouts", "watchdog_stops")}
    return {"kinds": per_kind, "seconds_per_call": seconds_per_call, "cpu_steal_pct": steal,
            "load_average_1min_at_end": os.getloadavg()[0]}


def print_run(transport: str, result: dict) -> None:
    print(f"\nnodes' transport {transport}: load {result['load_average_1min_at_start']:.2f} → "
          f"{result['load_average_1min_at_end']:.2f}, steal {result['cpu_steal_pct']:.1f} %, "
          f"{result['seconds_per_call']:.2f} s per call")
    print(f"sim: {result['node_transport']}")
    print(f"{'per 100 calls':<18}{'sim>50':>8}{'sim>200':>8}{'loop>50':>8}{'loop>200':>9}{'320-360':>8}"
          f"{'timeouts':>9}{'watchdog':>9}{'max gap ms':>11}{'calls':>6}{'failed':>7}")
    for kind, row in result["kinds"].items():
        c = row["per_100_calls"]
        print(f"{kind:<18}{c['sim_stalls_over_50ms']:>8}{c['sim_stalls_over_200ms']:>8}{c['loop_stalls_over_50ms']:>8}"
              f"{c['loop_stalls_over_200ms']:>9}{c['loop_stalls_320_360ms']:>8}{c['command_timeouts']:>9}"
              f"{c['watchdog_stops']:>9}{row['max_command_gap_ms']:>11.0f}{row['calls']:>6}{row['failed_calls']:>7}")
        if row["first_failure"]:
            print(f"  first failure: {row['first_failure']!r}")


def main(argv=None, results_dir: Path | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kinds", default="python,node,late-subscriber,late-service,ros2-topic-list,ros2-echo,"
                                           "ros2-param-get")
    parser.add_argument("--calls", type=int, default=40, help="calls of each kind")
    parser.add_argument("--block", type=int, default=10, help="calls per block (then a control block as long)")
    parser.add_argument("--pause-s", type=float, default=0.5, help="pause after each call")
    parser.add_argument("--warmup-s", type=float, default=3.0)
    parser.add_argument("--ros2", default="ros2", help="command that runs the ROS 2 CLI")
    parser.add_argument("--node-env", action="append", default=[], help="KEY=VALUE for the sim and controller")
    parser.add_argument("--call-env", action="append", default=[], help="KEY=VALUE for the calls")
    parser.add_argument("--transports", default="udp,default",
                        help="the nodes' EAC_DDS_TRANSPORT, one run each: udp (the package's), default (Fast DDS's)")
    results_dir = Path("bench_results") if results_dir is None else results_dir
    parser.add_argument("--output", default=str(results_dir / "cli_stall.json"))
    args = parser.parse_args(argv)
    hold_ros_domain()  # a domain no other session of this package holds, localhost discovery
    transports = [t for t in args.transports.split(",") if t]
    for transport in transports:
        if transport not in ("udp", "default"):
            raise SystemExit(f"--transports: 'udp' or 'default', got {transport!r}")
    result = {"settings": {"node_env": args.node_env, "call_env": args.call_env, "calls": args.calls,
                           "block": args.block, "pause_s": args.pause_s, "up_s": UP_S, "late_s": LATE_S},
              "machine": machine_info(), "runs": {}}
    base_env = list(args.node_env)
    for transport in transports:  # each its own sim and controller
        args.node_env = [*base_env, f"EAC_DDS_TRANSPORT={transport}"]
        load_start = os.getloadavg()
        run_result = run(args)
        run_result["load_average_1min_at_start"] = load_start[0]
        result["runs"][transport] = run_result
        print_run(transport, run_result)
    path = write_json(args.output, result)
    print(f"written to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
