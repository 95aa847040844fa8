"""sim ⇄ controller over DDS: real-time answer rate, command round trip, CPU, lockstep speed.

Targets (2 cores are enough): ≥ 99 % of states answered before the next
state, round-trip p99 ≤ 1 ms at 1 kHz real time, lockstep ≥ 2× real time.

1. **Real time**: ``sim`` (clock_mode realtime, 1 kHz) and ``controller`` as separate
   processes for ``--seconds``; the sim logs the wall time of every state it publishes
   and every command it receives (its ``latency_log_file`` parameter). Each command
   is matched to the last state published before it: round trip = command − state;
   "in time" = it came before the next state; a missed state is counted either as
   "round trip over one period" or, when its command still came within one period,
   as lost to a short interval (the next state went out early). CPU per process from psutil, as % of
   one core and per state (CPU time / states published in the same window: on a
   shared, noisy machine the steadier number).
2. **Floors**: the same measurement through a bare rclpy echo (tools/bench/dds_echo.py),
   once with rclpy's Python messages and once with CDR bytes as the nodes take and
   publish them; the echo's CPU per message is what DDS and the executor cost alone.
3. **Lockstep**: the same pair with clock_mode lockstep; real-time factor = simulated
   time / wall time from the sim's log.

The real-time and lockstep pairs run ``--repeats`` times (default 3, each after the
other); the run with the median answer rate (real time) and the median real-time
factor (lockstep) is reported in full, every run in one line, with its steal time.

    python -m energy_aware_controller.tools.bench.closed_loop [--seconds 30] [--repeats 3] [--output FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

from ...description import config_path
from ...processes import Children
from ...ros_domain import hold_ros_domain
from .stats import cpu_time_ticks, machine_info, steal_pct, summarize_us, write_json

def analyse(log: dict, period_s: float) -> dict:
    """Match commands to states (see module docstring)."""
    states = np.asarray(log["states"])
    commands = np.asarray(log["commands"])
    if states.size < 2 or commands.size == 0:
        return {"states": int(states.size), "commands": int(commands.size), "answered_in_time_pct": 0.0}
    index = np.searchsorted(states, commands, side="right") - 1
    valid = index >= 0
    index, commands = index[valid], commands[valid]
    if commands.size == 0:
        return {"states": int(states.size), "commands": 0, "answered_in_time_pct": 0.0}
    first = np.unique(index, return_index=True)[1]  # the first answer of each state
    index, commands = index[first], commands[first]
    rtt = commands - states[index]
    next_state = np.append(states[1:], np.inf)[index]
    in_time = commands < next_state
    counted = states.size - 1  # the last state has no "next" to beat
    in_time_count = int(np.sum(in_time[index < counted]))
    # each state's first command after it (in time or not): a miss whose command still came
    # within one period of its state lost to a short interval (the next state went out early
    # or this one late), the others to a slow round trip
    after = np.searchsorted(commands, states[:-1], side="left")
    has_after = after < commands.size
    first_after = np.where(has_after, commands[np.minimum(after, commands.size - 1)], np.inf)
    missed = first_after >= states[1:]
    return {
        "states": int(states.size), "commands": int(log["commands"].__len__()),
        "answered_in_time_pct": 100.0 * in_time_count / counted,
        "unanswered_states": int(counted - np.sum(index < counted)),
        "missed_within_one_period": int(np.sum(missed & (first_after - states[:-1] < period_s))),
        "missed_round_trip_over_one_period": int(np.sum(missed & (first_after - states[:-1] >= period_s))),
        "round_trip": summarize_us(rtt),
        "publish_interval": summarize_us(np.diff(states)),
        "publish_interval_p1_us": float(np.percentile(np.diff(states), 1) * 1e6),
        "simulated_s": states.size * period_s,
        "wall_s": float(states[-1] - states[0]),
    }


def _cpu_seconds(process: psutil.Process) -> float:
    times = process.cpu_times()
    children = sum(c.cpu_times().user + c.cpu_times().system for c in process.children(recursive=True))
    return times.user + times.system + children


def _per_state_us(cpu_s: dict, states, start: float, end: float) -> dict:
    count = int(np.sum((np.asarray(states) >= start) & (np.asarray(states) < end)))
    return {name: 1e6 * value / count if count else float("nan") for name, value in cpu_s.items()}


def run_pair(mode: str, seconds: float, work: Path, warmup_s: float = 2.0) -> dict:
    """The pair for ``seconds``, measured from ``warmup_s`` after the controller's first tick."""
    log_path = work / f"latency-{mode}.json"
    with Children(work) as children:
        sim_process = children.start("sim", [
            "--ros-args", "-p", f"clock_mode:={mode}", "-p", f"latency_log_file:={log_path}",
            "-p", "lockstep_timeout_s:=1.0", "-p", "command_timeout_s:=1.0"], tag=f"sim-{mode}")
        sim = psutil.Process(sim_process.pid)
        controller_process = children.start("controller", [
            "--ros-args", "--params-file", str(config_path("iiwa7.yaml")), "-p", "use_sim_time:=true",
            "-p", "watchdog_timeout_s:=1.0"], tag=f"controller-{mode}")
        controller = psutil.Process(controller_process.pid)
        if not controller_process.wait_for_output("active: holding", 120.0):  # start-up time varies with load
            raise RuntimeError(f"the controller never ticked:\n{controller_process.output()[-3000:]}")
        time.sleep(warmup_s)
        cpu_start = {"sim": _cpu_seconds(sim), "controller": _cpu_seconds(controller)}
        wall_start, window_start = time.monotonic(), time.perf_counter()  # perf_counter: the log's clock
        ticks_start = cpu_time_ticks()
        time.sleep(seconds)
        wall, window_end = time.monotonic() - wall_start, time.perf_counter()
        steal = steal_pct(ticks_start, cpu_time_ticks())
        cpu_s = {name: _cpu_seconds(p) - cpu_start[name] for name, p in (("sim", sim), ("controller", controller))}
        cpu = {name: 100.0 * value / wall for name, value in cpu_s.items()}
        load = os.getloadavg()[0]
    if not log_path.exists():  # the sim writes it when it shuts down
        raise RuntimeError(f"the sim wrote no latency log {log_path} (exit code {sim_process.popen.returncode}); "
                           f"its output:\n{sim_process.output()[-3000:]}")
    log = json.loads(log_path.read_text())
    cpu_per_state = _per_state_us(cpu_s, log["states"], window_start, window_end)
    # the CPU window only (the answers to its last states may come just after it)
    log = {"states": [t for t in log["states"] if window_start <= t < window_end],
           "commands": [t for t in log["commands"] if window_start <= t < window_end + 0.05]}
    result = analyse(log, 0.001)
    result["cpu_pct_of_one_core"] = cpu
    result["cpu_us_per_state"] = cpu_per_state
    result["load_average_1min_at_end"] = load
    result["cpu_steal_pct"] = steal
    if mode == "lockstep" and result.get("wall_s"):
        result["real_time_factor"] = result["simulated_s"] / result["wall_s"]
    return result


def run_floor(seconds: float, work: Path, raw: bool = False) -> dict:
    out = work / f"latency-floor{'-raw' if raw else ''}.json"
    module = [sys.executable, "-m", "energy_aware_controller.tools.bench.dds_echo"] + (["--raw"] if raw else [])
    echo = subprocess.Popen(module + ["--role", "echo"], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        echo_process = psutil.Process(echo.pid)
        echo_cpu_start = _cpu_seconds(echo_process)
        ticks_start = cpu_time_ticks()
        ping = subprocess.run(module + ["--role", "ping", "--seconds", str(seconds), "--output", str(out)],
                              timeout=seconds + 60, capture_output=True, start_new_session=True)
        echo_cpu_s = _cpu_seconds(echo_process) - echo_cpu_start
        steal = steal_pct(ticks_start, cpu_time_ticks())
        if ping.returncode != 0:
            raise RuntimeError(f"dds_echo ping failed: {ping.stderr.decode()[-2000:]}")
    finally:
        os.killpg(echo.pid, signal.SIGINT)
        try:
            echo.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(echo.pid, signal.SIGKILL)
            echo.wait()
    result = analyse(json.loads(out.read_text()), 0.001)
    # the echo's CPU over the ping's whole run (start-up included) per state answered
    result["echo_cpu_us_per_message"] = 1e6 * echo_cpu_s / max(result["commands"], 1)
    result["cpu_steal_pct"] = steal
    return result


def _run_summary(run: dict) -> dict:
    return {"answered_in_time_pct": run.get("answered_in_time_pct"),
            "round_trip_p99_us": run.get("round_trip", {}).get("p99_us"),
            "real_time_factor": run.get("real_time_factor"), "cpu_steal_pct": run.get("cpu_steal_pct"),
            "load_average_1min_at_end": run.get("load_average_1min_at_end")}


def _run_line(run: dict) -> str:
    summary = _run_summary(run)
    nan = float("nan")
    if summary["real_time_factor"] is not None:
        head = f"real-time factor {summary['real_time_factor']:.2f}"
    else:
        head = (f"{summary['answered_in_time_pct']:.2f} % in time, round trip p99 "
                f"{summary['round_trip_p99_us'] or nan:.0f} us")
    return f"{head}; steal {summary['cpu_steal_pct']:.1f} %, load {summary['load_average_1min_at_end']:.1f}"


def _median_run(runs: list[dict], key: str) -> dict:
    """The run whose ``key`` is the median (the lower middle one of an even count)."""
    ranked = sorted(runs, key=lambda r: r.get(key) if r.get(key) is not None else float("-inf"))
    return ranked[(len(ranked) - 1) // 2]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="measurement time per phase (s)")
    parser.add_argument("--lockstep-seconds", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs of the real-time and the lockstep pair; the median run of each is reported")
    parser.add_argument("--output", default="bench_results/closed_loop.json")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    hold_ros_domain()  # a domain no other session of this package holds, localhost discovery
    realtime_runs, lockstep_runs = [], []
    with tempfile.TemporaryDirectory(prefix="eac-bench-") as tmp:
        work = Path(tmp)
        for run in range(1, args.repeats + 1):
            print(f"[{run}/{args.repeats}] real time 1 kHz, {args.seconds:.0f} s ...", flush=True)
            realtime_runs.append(run_pair("realtime", args.seconds, work))
            print(f"[{run}/{args.repeats}]   {_run_line(realtime_runs[-1])}", flush=True)
            print(f"[{run}/{args.repeats}] lockstep, {args.lockstep_seconds:.0f} s ...", flush=True)
            lockstep_runs.append(run_pair("lockstep", args.lockstep_seconds, work))
            print(f"[{run}/{args.repeats}]   {_run_line(lockstep_runs[-1])}", flush=True)
        print(f"floor (bare rclpy echo), {args.seconds:.0f} s ...", flush=True)
        floor = run_floor(args.seconds, work)
        print(f"floor (bare rclpy echo of CDR bytes), {args.seconds:.0f} s ...", flush=True)
        floor_raw = run_floor(args.seconds, work, raw=True)
    realtime = _median_run(realtime_runs, "answered_in_time_pct")
    lockstep = _median_run(lockstep_runs, "real_time_factor")
    result = {"benchmark": "closed_loop", "realtime": realtime, "floor_dds_echo": floor,
              "floor_dds_echo_raw": floor_raw, "lockstep": lockstep,
              "realtime_runs": [_run_summary(r) for r in realtime_runs],
              "lockstep_runs": [_run_summary(r) for r in lockstep_runs],
              "targets": {"answered_in_time_pct": 99.0, "round_trip_p99_us": 1000.0, "lockstep_rtf": 2.0},
              "machine": machine_info()}
    rt, fl = realtime.get("round_trip", {}), floor.get("round_trip", {})
    result["ratio_round_trip_median_to_floor"] = rt.get("median_us", np.nan) / fl.get("median_us", np.nan)
    nan = float("nan")

    def cpu(phase: dict) -> str:
        pct, per = phase["cpu_pct_of_one_core"], phase["cpu_us_per_state"]
        return (f"CPU sim {pct['sim']:.0f} % ({per['sim']:.0f} us/state), controller {pct['controller']:.0f} % "
                f"({per['controller']:.0f} us/state) of one core; load {phase['load_average_1min_at_end']:.1f}; "
                f"steal {phase['cpu_steal_pct']:.1f} %")
    print("runs (real time): " + "; ".join(_run_line(r) for r in realtime_runs))
    print("runs (lockstep): " + "; ".join(_run_line(r) for r in lockstep_runs))
    print(f"median run, real time: {realtime['answered_in_time_pct']:.2f} % of {realtime['states']} states "
          f"answered before the next; round trip median {rt.get('median_us', nan):.0f} us, "
          f"p99 {rt.get('p99_us', nan):.0f} us; "
          f"{cpu(realtime)}")
    print(f"  missed: {realtime.get('missed_round_trip_over_one_period', 0)} with a round trip over one period, "
          f"{realtime.get('missed_within_one_period', 0)} answered within one period but after an early next state; "
          f"publish interval p1 {realtime.get('publish_interval_p1_us', nan):.0f} us, "
          f"p99 {realtime.get('publish_interval', {}).get('p99_us', nan):.0f} us")
    for label, phase in (("bare rclpy echo", floor), ("bare rclpy echo of CDR bytes", floor_raw)):
        trip = phase.get("round_trip", {})
        print(f"floor ({label}): {phase['answered_in_time_pct']:.2f} % in time; round trip median "
              f"{trip.get('median_us', nan):.0f} us, p99 {trip.get('p99_us', nan):.0f} us; echo CPU "
              f"{phase['echo_cpu_us_per_message']:.0f} us/message; steal {phase['cpu_steal_pct']:.1f} %")
    print(f"ratio round trip median / floor (rclpy echo) {result['ratio_round_trip_median_to_floor']:.2f}")
    print(f"median run, lockstep: real-time factor {lockstep.get('real_time_factor', nan):.2f}; {cpu(lockstep)}")
    print(f"wrote {write_json(args.output, result)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
