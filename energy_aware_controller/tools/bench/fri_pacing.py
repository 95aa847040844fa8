"""Benchmark of the FRI robot emulator's send loop: does it keep its period?

The emulator runs as the ``fri_robot`` node runs it (:class:`~..fri.emulator.process.FriRobotEmulatorProcess`,
SCHED_FIFO ``realtime_priority`` when the machine allows it), answered by a
minimal torque client in a process of its own (same priority) so that the
session reaches COMMANDING_ACTIVE and the plant is stepped every cycle. Measured
over the window after COMMANDING_ACTIVE, once on the idle machine and once with
``hogs`` processes spinning on the CPU (:mod:`.cpu_hog`, normal priority):

* from the emulator (:class:`~..fri.emulator.pacing.Pacing`): slots of the 1 ms
  grid, share sent on time (at most half a period after the slot), late ones,
  skipped ones, lateness and gaps between sends p99 / max;
* from the client, independently: the gaps between the kernel's receive time
  stamps of consecutive monitoring messages, p99 / max, and messages per second;
* a floor, in the same conditions: a bare Python loop at the same priority that
  only waits for the same 1 ms grid of slots (``select`` with a time-out, as the
  emulator) and notes its lateness — what this machine lets any Python process
  at that priority keep, without the emulator's work; and the CPU time the
  hypervisor stole over the window (``/proc/stat``), since a stolen tick stalls
  every process on that CPU, real-time or not;
* the machine's own stalls, in the same window: one probe per CPU, pinned to it,
  one step below the emulator's priority, waits for the same grid and notes every
  wake-up more than half a period late as the interval from its slot to the wake-up.
  Where the probes of *every* CPU were late at once, no process of this machine ran
  (the hypervisor held the whole virtual machine), so no send loop could have been
  on time: those slots are the machine's (``machine_stalled_slots``, a lower bound,
  since a stall may begin before the slot a probe waited for), and
  ``on_time_pct_of_slots_the_machine_ran`` leaves them out.

The client, the floor and the probes are modules of their own (:mod:`.fri_pacing_client`,
:mod:`.fri_pacing_floor`, :mod:`.fri_stall_probe`). :func:`run_pacing_bench` interleaves
the conditions over repeated rounds and summarizes them (``scripts/bench_fri --pacing``).

Target (issue "FRI as KUKA's own clients speak it"): ≥ 99.5 % of the slots on
time with two hogs.
"""
from __future__ import annotations

import json
import os
import platform
import signal
import subprocess
import time
from pathlib import Path

from .measuring_process import module_command
from .stats import median, percentile_us

PACING_TARGET_PCT = 99.5


def start_stall_probes(duration_s: float, period_ms: int, realtime_priority: int) -> list:
    """One probe per CPU this process may use (see module docstring), running ``duration_s``."""
    priority = max(1, realtime_priority - 1) if realtime_priority > 0 else 0
    return [subprocess.Popen(module_command("fri_stall_probe", cpu, period_ms * 1_000_000, duration_s, priority),
                             stdout=subprocess.PIPE, text=True, start_new_session=True)
            for cpu in sorted(os.sched_getaffinity(0))]


def collect_stall_probes(probes: list, timeout_s: float) -> list[list[tuple[int, int]]]:
    """The late intervals ``(slot_ns, woke_ns)`` of every probe, monotonic clock."""
    intervals = []
    for probe in probes:
        output, _ = probe.communicate(timeout=timeout_s)
        if probe.returncode != 0:
            raise RuntimeError(f"a stall probe exited with {probe.returncode}")
        intervals.append([tuple(pair) for pair in json.loads(output)])
    return intervals


def machine_stall(intervals_per_cpu: list[list[tuple[int, int]]], period_ns: int) -> dict:
    """Where the late intervals of every CPU's probe overlap: the machine ran nothing.

    Returns the number of such stalls, their total length (ms) and the slots of the
    grid they cover (total length over the period, rounded down)."""
    if not intervals_per_cpu or any(not intervals for intervals in intervals_per_cpu):
        return {"machine_stalls": 0, "machine_stalled_ms": 0.0, "machine_stalled_slots": 0}
    common = sorted(intervals_per_cpu[0])
    for intervals in intervals_per_cpu[1:]:
        other = sorted(intervals)
        overlap, i, j = [], 0, 0
        while i < len(common) and j < len(other):
            start, end = max(common[i][0], other[j][0]), min(common[i][1], other[j][1])
            if start < end:
                overlap.append((start, end))
            if common[i][1] < other[j][1]:
                i += 1
            else:
                j += 1
        common = overlap
    total_ns = sum(end - start for start, end in common)
    return {"machine_stalls": len(common), "machine_stalled_ms": round(total_ns / 1e6, 3),
            "machine_stalled_slots": int(total_ns // period_ns)}


def share_of_running_slots(on_time: int, slots: int, stalled_slots: int) -> float:
    """On-time share (%) of the slots in which the machine ran anything."""
    running = slots - min(stalled_slots, slots)
    return round(100.0 * on_time / running, 3) if running > 0 else float("nan")


def run_floor(duration_s: float, period_ms: int = 1, hogs: int = 0, realtime_priority: int = 40) -> dict:
    """The pacing floor (see module docstring) with ``hogs`` CPU hogs."""
    from .stats import cpu_time_ticks, steal_pct

    hog_processes = [subprocess.Popen(module_command("cpu_hog"), start_new_session=True)
                     for _ in range(hogs)]
    probes: list = []
    try:
        ticks = cpu_time_ticks()
        probes = start_stall_probes(duration_s, period_ms, realtime_priority)
        output = subprocess.run(module_command("fri_pacing_floor", period_ms * 1_000_000, duration_s,
                                                realtime_priority),
                                capture_output=True, text=True, timeout=duration_s + 60, check=True).stdout
        steal = steal_pct(ticks, cpu_time_ticks())
        stalls = machine_stall(collect_stall_probes(probes, 30.0), period_ms * 1_000_000)
    finally:
        for process in hog_processes + [probe for probe in probes if probe.poll() is None]:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=5)
    result = json.loads(output)
    lateness_ns = result.pop("lateness_ns")
    result["lateness_p99_us"] = percentile_us(lateness_ns, 99)
    result["lateness_max_us"] = max(lateness_ns) / 1000.0
    slots = result["on_time"] + result["late"] + result["skipped"]
    return dict(result, hogs=hogs, slots=slots, on_time_pct=round(100.0 * result["on_time"] / slots, 3),
                cpu_steal_pct=steal, **stalls,
                on_time_pct_of_slots_the_machine_ran=share_of_running_slots(result["on_time"], slots,
                                                                            stalls["machine_stalled_slots"]))


def run_pacing(duration_s: float, period_ms: int = 1, hogs: int = 0, fri_version: str = "1.15",
               realtime_priority: int = 40) -> dict:
    """One measurement (see module docstring); returns the numbers as a dict."""
    from ...fri.emulator.config import EmulatorConfig
    from ...fri.emulator.process import FriRobotEmulatorProcess
    from .stats import cpu_time_ticks, steal_pct

    hog_processes = [subprocess.Popen(module_command("cpu_hog"), start_new_session=True)
                     for _ in range(hogs)]
    read_fd, write_fd = os.pipe()
    client = subprocess.Popen(module_command("fri_pacing_client", f"/dev/fd/{read_fd}", fri_version, realtime_priority),
                              stdout=subprocess.PIPE, text=True, pass_fds=(read_fd,), start_new_session=True)
    os.close(read_fd)
    control = os.fdopen(write_fd, "w")
    emulator = None
    events: list = []
    probes: list = []
    try:
        client_port = int(client.stdout.readline())
        config = EmulatorConfig(fri_version=fri_version, send_period_ms=period_ms, client_port=client_port,
                                bind_port=0)
        emulator = FriRobotEmulatorProcess(config, realtime_priority=realtime_priority, report_period_s=0.1,
                                           on_event=lambda level, text: events.append((level, text)))
        emulator.start()
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            report = emulator.report()
            if report is not None and report.status.session_state == "COMMANDING_ACTIVE":
                break
            time.sleep(0.05)
        else:
            raise RuntimeError(f"the emulator never reached COMMANDING_ACTIVE: {emulator.report()}")
        time.sleep(0.5)
        start = emulator.report()
        ticks = cpu_time_ticks()
        probes = start_stall_probes(duration_s, period_ms, realtime_priority)
        control.write("start\n")
        control.flush()
        time.sleep(duration_s)
        steal = steal_pct(ticks, cpu_time_ticks())
        stalls = machine_stall(collect_stall_probes(probes, 30.0), period_ms * 1_000_000)
        control.write("stop\n")
        control.flush()
        arrivals = json.loads(client.stdout.readline())
        time.sleep(0.3)
        end = emulator.report()  # the newest, after the window (pacing counts are cumulative)
    finally:
        if emulator is not None:
            emulator.stop()
        for process in [client, *hog_processes, *probes]:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.wait(timeout=5)
        control.close()
    s0, s1 = start.pacing, end.pacing
    slots = s1.slots - s0.slots
    on_time = s1.on_time - s0.on_time
    gaps_ns = [b - a for a, b in zip(arrivals, arrivals[1:])]
    window_s = (arrivals[-1] - arrivals[0]) / 1e9 if len(arrivals) > 1 else float("nan")
    counters0, counters1 = start.status.counters, end.status.counters
    return {
        "hogs": hogs,
        "cpu_steal_pct": steal,
        **stalls,
        "fri_version": fri_version,
        "period_ms": period_ms,
        "emulator": {
            "slots": slots,
            "on_time": on_time,
            "late": s1.late - s0.late,
            "skipped": s1.skipped - s0.skipped,
            "on_time_pct": round(100.0 * on_time / slots, 3) if slots else float("nan"),
            "on_time_pct_of_slots_the_machine_ran": share_of_running_slots(on_time, slots,
                                                                           stalls["machine_stalled_slots"]),
            # the emulator's percentiles are over its whole run (start-up included), the maxima too
            "lateness_p99_us_whole_run": s1.lateness_p99_us,
            "lateness_max_us_whole_run": s1.lateness_max_us,
            "gap_p99_us_whole_run": s1.gap_p99_us,
            "gap_max_us_whole_run": s1.gap_max_us,
            "overruns": counters1.overruns - counters0.overruns,
            "missed_replies": counters1.missed_replies - counters0.missed_replies,
            "end_session_state": end.status.session_state,
        },
        "client": {
            "messages": len(arrivals),
            "window_s": round(window_s, 3),
            "messages_per_s": round((len(arrivals) - 1) / window_s, 1) if len(arrivals) > 1 else float("nan"),
            "gap_p50_us": percentile_us(gaps_ns, 50),
            "gap_p99_us": percentile_us(gaps_ns, 99),
            "gap_max_us": max(gaps_ns) / 1000.0 if gaps_ns else float("nan"),
            "gaps_over_1_5_periods": sum(gap > 1.5 * period_ms * 1e6 for gap in gaps_ns),
        },
        "scheduling": [text for _, text in events if "send loop" in text],
    }


def pacing_summary(result: dict) -> dict:
    """Per condition (floor or FRI version, hogs): the on-time share of every repetition,
    their median, min and max, the share pooled over all slots, and the ratio of the
    emulator's off-time share (100 % − on time) to the floor's, both medians."""
    conditions: dict = {}
    for floor in result["floor"]:
        conditions.setdefault(("floor", floor["hogs"]), []).append(
            (floor["on_time_pct"], floor["on_time"], floor["slots"], floor["on_time_pct_of_slots_the_machine_ran"],
             floor["machine_stalled_slots"]))
    for run in result["runs"]:
        emulator = run["emulator"]
        conditions.setdefault((run["fri_version"], run["hogs"]), []).append(
            (emulator["on_time_pct"], emulator["on_time"], emulator["slots"],
             emulator["on_time_pct_of_slots_the_machine_ran"], run["machine_stalled_slots"]))
    summary = {}
    for (name, hogs), entries in conditions.items():
        shares = [entry[0] for entry in entries]
        summary[f"{name}/{hogs}_hogs"] = {
            "kind": name, "hogs": hogs, "repetitions": len(entries), "on_time_pct": shares,
            "on_time_pct_median": round(median(shares), 3), "on_time_pct_min": min(shares),
            "on_time_pct_max": max(shares),
            "on_time_pct_pooled": round(100.0 * sum(e[1] for e in entries) / max(1, sum(e[2] for e in entries)), 3),
            "machine_stalled_slots": [entry[4] for entry in entries],
            "on_time_pct_of_slots_the_machine_ran": [entry[3] for entry in entries],
            "on_time_pct_of_slots_the_machine_ran_median": round(median([entry[3] for entry in entries]), 3)}
    for entry in summary.values():
        floor = summary.get(f"floor/{entry['hogs']}_hogs")
        if entry["kind"] != "floor" and floor is not None:
            floor_off = 100.0 - floor["on_time_pct_median"]
            entry["off_time_ratio_to_floor"] = (round((100.0 - entry["on_time_pct_median"]) / floor_off, 2)
                                                if floor_off > 0 else None)
            if entry["hogs"] == 2:
                entry["target_met"] = entry["on_time_pct_median"] >= PACING_TARGET_PCT
                entry["target_met_on_slots_the_machine_ran"] = (
                    entry["on_time_pct_of_slots_the_machine_ran_median"] >= PACING_TARGET_PCT)
    return summary


def run_pacing_bench(duration_s: float, period_ms: int, versions: list[str], output: Path,
                     repetitions: int = 5, realtime_priority: int = 40) -> dict:
    """``repetitions`` rounds, each: per hog count (0, 2) the floor, then the emulator per
    version; the conditions interleave, so a slow stretch of the machine falls on all.
    Prints the summary and writes everything to ``output`` (JSON)."""
    result = {"target_on_time_pct_with_2_hogs": PACING_TARGET_PCT,
              "target_judged_on": "the median of the repetitions", "period_ms": period_ms,
              "window_s": duration_s, "repetitions": repetitions, "runs": [], "floor": []}
    for repetition in range(repetitions):
        for hogs in (0, 2):
            print(f"[bench_fri] pacing {repetition + 1}/{repetitions}: floor (a bare loop on the grid), "
                  f"{hogs} hogs, {duration_s} s", flush=True)
            result["floor"].append(dict(run_floor(duration_s, period_ms, hogs, realtime_priority),
                                        repetition=repetition))
            for version in versions:
                print(f"[bench_fri] pacing {repetition + 1}/{repetitions}: emulator (FRI {version}), {hogs} hogs, "
                      f"{duration_s} s", flush=True)
                result["runs"].append(dict(run_pacing(duration_s, period_ms, hogs, version, realtime_priority),
                                           repetition=repetition))
    result["summary"] = pacing_summary(result)
    result["machine"] = {"cpus": os.cpu_count(), "load_average_1_5_15": list(os.getloadavg()),
                         "python": platform.python_version(), "platform": platform.platform()}
    result["time"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(result, indent=2) + "\n")
    lines = [f"FRI emulator pacing at {period_ms} ms, {repetitions} x {duration_s} s per condition (on time = sent "
             f"at most half a period after its slot; median of the repetitions [min-max], pooled)"]
    for entry in result["summary"].values():
        name = "floor (bare loop)" if entry["kind"] == "floor" else f"emulator FRI {entry['kind']}"
        text = (f"  {name}, {entry['hogs']} hogs: {entry['on_time_pct_median']:.2f} % "
                f"[{entry['on_time_pct_min']:.2f}-{entry['on_time_pct_max']:.2f}], "
                f"pooled {entry['on_time_pct_pooled']:.2f} %")
        text += (f"; of the slots the machine ran {entry['on_time_pct_of_slots_the_machine_ran_median']:.2f} % "
                 f"(machine stalled {min(entry['machine_stalled_slots'])}-{max(entry['machine_stalled_slots'])} slots)")
        if entry.get("off_time_ratio_to_floor") is not None:
            text += f"; off-time {entry['off_time_ratio_to_floor']:.2f} x the floor's"
        if "target_met" in entry:
            text += (" (target met)" if entry["target_met"] else f" (target {PACING_TARGET_PCT} % NOT met)")
            text += (" (met on the slots the machine ran)" if entry["target_met_on_slots_the_machine_ran"]
                     else " (NOT met on the slots the machine ran either)")
        lines.append(text)
    steal = [run["cpu_steal_pct"] for run in result["runs"]] + [floor["cpu_steal_pct"] for floor in result["floor"]]
    late_gaps = [run["client"]["gap_p99_us"] for run in result["runs"]]
    lines.append(f"  client-side gaps p99 {min(late_gaps):.0f}-{max(late_gaps):.0f} us; steal "
                 f"{min(steal):.2f}-{max(steal):.2f} %; load average {os.getloadavg()[0]:.2f} on "
                 f"{os.cpu_count()} cpus; written to {output}")
    print("\n".join(lines))
    return result
