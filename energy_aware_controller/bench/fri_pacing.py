"""Benchmark of the FRI robot emulator's send loop: does it keep its period?

The emulator runs as the ``fri_robot`` node runs it (:class:`~..fri.robot_emulator_process.FriRobotEmulatorProcess`,
SCHED_FIFO ``realtime_priority`` when the machine allows it), answered by a
minimal torque client in a process of its own (same priority) so that the
session reaches COMMANDING_ACTIVE and the plant is stepped every cycle. Measured
over the window after COMMANDING_ACTIVE, once on the idle machine and once with
``hogs`` processes spinning on the CPU (``while True: pass``, normal priority):

* from the emulator (:class:`~..fri.robot_emulator.Pacing`): slots of the 1 ms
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

Target (issue "FRI as KUKA's own clients speak it"): ≥ 99.5 % of the slots on
time with two hogs.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

PACING_CLIENT = textwrap.dedent("""
    import json, os, socket, sys, time, gc
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[3])))
    except OSError:
        pass
    from energy_aware_controller.fri.commands import build_command
    from energy_aware_controller.fri.receive_timestamps import enable_receive_timestamps, receive_with_timestamp
    from energy_aware_controller.fri.schema import schema_for
    from energy_aware_controller.fri.wire import COMMAND_MESSAGE_ID, encode_command, encode_payload, parse_monitoring
    schema = schema_for(sys.argv[2])
    active = schema.enum_value("FRISessionState", "COMMANDING_ACTIVE")
    monitoring = schema.monitoring_message()
    command = schema.command_message()
    command.header.messageIdentifier = COMMAND_MESSAGE_ID
    command.commandData.jointPosition.value.extend([0.0] * 7)
    command.commandData.jointTorque.value.extend([0.0] * 7)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    enable_receive_timestamps(sock)
    sock.settimeout(0.2)
    print(sock.getsockname()[1], flush=True)
    gc.collect(); gc.freeze(); gc.disable()
    counter = 0
    arrivals = []  # kernel receive time stamps (ns) of messages in COMMANDING_ACTIVE, while recording
    recording = False
    control = open(sys.argv[1])
    os.set_blocking(control.fileno(), False)
    while True:
        try:
            data, address, arrival_ns = receive_with_timestamp(sock)
        except socket.timeout:
            data = None
        line = control.readline()
        if line.strip() == "start":
            recording, arrivals = True, []
        elif line.strip() == "stop":
            print(json.dumps(arrivals), flush=True)
            break
        if data is None:
            continue
        parse_monitoring(schema, data, monitoring)
        if monitoring.connectionInfo.sessionState == active:
            if recording:
                arrivals.append(arrival_ns)
            command.header.sequenceCounter = counter
            command.header.reflectedSequenceCounter = monitoring.header.sequenceCounter
            command.commandData.jointPosition.value[:] = monitoring.ipoData.jointPosition.value
            payload = encode_payload(schema, command.SerializeToString())
        else:
            reply = build_command(schema, monitoring, counter, None)
            payload = encode_command(reply) if reply is not None else None
        if payload is not None:
            sock.sendto(payload, address)
            counter = (counter + 1) % 2**32
""")


PACING_FLOOR = textwrap.dedent("""
    import gc, json, os, select, sys, time
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[3])))
    except OSError:
        pass
    gc.collect(); gc.freeze(); gc.disable()
    period_ns, duration_s = int(sys.argv[1]), float(sys.argv[2])
    half_ns = period_ns // 2
    slot_ns = time.monotonic_ns()
    end_ns = slot_ns + int(duration_s * 1e9)
    on_time = late = skipped = 0
    lateness_ns = []
    while slot_ns < end_ns:
        while True:
            wait_ns = slot_ns - time.monotonic_ns()
            if wait_ns <= 0:
                break
            select.select([], [], [], wait_ns / 1e9)
        late_ns = time.monotonic_ns() - slot_ns
        lateness_ns.append(late_ns)
        if late_ns <= half_ns:
            on_time += 1
        else:
            late += 1
        slot_ns += period_ns
        behind_ns = time.monotonic_ns() - slot_ns
        if behind_ns > half_ns:
            missed = behind_ns // period_ns + (behind_ns % period_ns > half_ns)
            skipped += missed
            slot_ns += missed * period_ns
    lateness_ns.sort()
    print(json.dumps({"on_time": on_time, "late": late, "skipped": skipped,
                      "lateness_p99_us": lateness_ns[int(0.99 * len(lateness_ns))] / 1000.0,
                      "lateness_max_us": lateness_ns[-1] / 1000.0}), flush=True)
""")


STALL_PROBE = textwrap.dedent("""
    import gc, json, os, select, sys, time
    os.sched_setaffinity(0, {int(sys.argv[1])})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[4])))
    except OSError:
        pass
    gc.collect(); gc.freeze(); gc.disable()
    period_ns, duration_s = int(sys.argv[2]), float(sys.argv[3])
    half_ns = period_ns // 2
    slot_ns = time.monotonic_ns()
    end_ns = slot_ns + int(duration_s * 1e9)
    late = []
    while slot_ns < end_ns:
        while True:
            wait_ns = slot_ns - time.monotonic_ns()
            if wait_ns <= 0:
                break
            select.select([], [], [], wait_ns / 1e9)
        now_ns = time.monotonic_ns()
        if now_ns - slot_ns > half_ns:
            late.append((slot_ns, now_ns))
            slot_ns = now_ns
        slot_ns += period_ns
    print(json.dumps(late), flush=True)
""")


def start_stall_probes(duration_s: float, period_ms: int, realtime_priority: int) -> list:
    """One probe per CPU this process may use (see module docstring), running ``duration_s``."""
    priority = max(1, realtime_priority - 1) if realtime_priority > 0 else 0
    return [subprocess.Popen([sys.executable, "-c", STALL_PROBE, str(cpu), str(period_ms * 1_000_000),
                              str(duration_s), str(priority)], stdout=subprocess.PIPE, text=True,
                             start_new_session=True)
            for cpu in sorted(os.sched_getaffinity(0))]


def collect_stall_probes(probes: list, timeout_s: float) -> list[list[tuple[int, int]]]:
    """The late intervals ``(slot_ns, woke_ns)`` of every probe, monotonic clock."""
    import json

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
    import json

    from .stats import cpu_time_ticks, steal_pct

    hog_processes = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
                     for _ in range(hogs)]
    probes: list = []
    try:
        ticks = cpu_time_ticks()
        probes = start_stall_probes(duration_s, period_ms, realtime_priority)
        output = subprocess.run([sys.executable, "-c", PACING_FLOOR, str(period_ms * 1_000_000), str(duration_s),
                                 str(realtime_priority)], capture_output=True, text=True, timeout=duration_s + 60,
                                check=True).stdout
        steal = steal_pct(ticks, cpu_time_ticks())
        stalls = machine_stall(collect_stall_probes(probes, 30.0), period_ms * 1_000_000)
    finally:
        for process in hog_processes + [probe for probe in probes if probe.poll() is None]:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=5)
    result = json.loads(output)
    slots = result["on_time"] + result["late"] + result["skipped"]
    return dict(result, hogs=hogs, slots=slots, on_time_pct=round(100.0 * result["on_time"] / slots, 3),
                cpu_steal_pct=steal, **stalls,
                on_time_pct_of_slots_the_machine_ran=share_of_running_slots(result["on_time"], slots,
                                                                            stalls["machine_stalled_slots"]))


def _percentile_us(values_ns: list[int], p: float) -> float:
    if not values_ns:
        return float("nan")
    ordered = sorted(values_ns)
    return ordered[min(len(ordered) - 1, max(0, int(round(p / 100.0 * len(ordered) + 0.5)) - 1))] / 1000.0


def run_pacing(duration_s: float, period_ms: int = 1, hogs: int = 0, fri_version: str = "1.15",
               realtime_priority: int = 40) -> dict:
    """One measurement (see module docstring); returns the numbers as a dict."""
    import json

    from ..fri.robot_emulator import EmulatorConfig
    from ..fri.robot_emulator_process import FriRobotEmulatorProcess
    from .stats import cpu_time_ticks, steal_pct

    hog_processes = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
                     for _ in range(hogs)]
    read_fd, write_fd = os.pipe()
    client = subprocess.Popen([sys.executable, "-c", PACING_CLIENT, f"/dev/fd/{read_fd}", fri_version,
                               str(realtime_priority)], stdout=subprocess.PIPE, text=True, pass_fds=(read_fd,),
                              start_new_session=True)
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
            "gap_p50_us": _percentile_us(gaps_ns, 50),
            "gap_p99_us": _percentile_us(gaps_ns, 99),
            "gap_max_us": max(gaps_ns) / 1000.0 if gaps_ns else float("nan"),
            "gaps_over_1_5_periods": sum(gap > 1.5 * period_ms * 1e6 for gap in gaps_ns),
        },
        "scheduling": [text for _, text in events if "send loop" in text],
    }
