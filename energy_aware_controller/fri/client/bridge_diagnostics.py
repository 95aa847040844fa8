"""What the ``fri_bridge`` node reports on ``/diagnostics`` (ROS-free): the level and
message of its FRI connection, and the values beside them.

The levels are those of ``diagnostic_msgs/DiagnosticStatus``; the first rule that
applies gives the level:

* ERROR: no monitoring messages from the robot (not connected);
* ERROR: a safety state other than normal operation;
* ERROR: zero overlay torque by decision (the gravity check failed or has not passed
  yet), with the reason;
* WARN: a session state other than ``COMMANDING_ACTIVE``;
* WARN: no fresh ``effort_commands`` (the client sends zero overlay torque);
* WARN: a connection quality below ``GOOD``;
* OK: "commanding".

The values hold the client's status, its counters, the turnaround, CPU and delivery
histograms' summaries, the torque guard's counts and the client process's own counters,
each under its field's name.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
GOOD_QUALITIES = ("GOOD", "EXCELLENT")
NORMAL_SAFETY_STATES = ("", "NORMAL_OPERATION")  # "" when the robot's message carries none


def connection_health(status) -> tuple[int, str]:
    """Level and message of a :class:`~.client_status.FriClientStatus` (module docstring)."""
    if not status.connected:
        return ERROR, "no monitoring messages from the robot"
    if status.safety_state not in NORMAL_SAFETY_STATES:
        return ERROR, f"robot safety state {status.safety_state}"
    if not status.torque_enabled:
        return ERROR, f"zero torque: {status.torque_disabled_reason}"
    if status.session_state != "COMMANDING_ACTIVE":
        return WARN, f"session {status.session_state}"
    if not status.command_fresh:
        return WARN, "no fresh effort command: zero overlay torque"
    if status.quality not in GOOD_QUALITIES:
        return WARN, f"connection quality {status.quality}"
    return OK, "commanding"


@dataclass(frozen=True)
class BridgeDiagnostics:
    level: int
    message: str
    values: dict  # key -> value as the string /diagnostics carries


def bridge_diagnostics(config, report, gravity_status: str, process_counters, client_pid) -> BridgeDiagnostics:
    """The bridge's status from its client's ``config``
    (:class:`~.client_config.FriClientConfig`), the client's ``report``
    (:class:`~.client_status.FriClientReport`), the gravity check's last verdict and the
    client process's counters and process id."""
    status = report.status
    level, message = connection_health(status)
    values = {
        "fri_version": config.fri_version,
        "session_state": status.session_state,
        "quality": status.quality,
        "safety_state": status.safety_state,
        "client_command_mode": status.client_command_mode,
        "send_period_ms": status.send_period_ms,
        "receive_multiplier": status.receive_multiplier,
        "connected": status.connected,
        "remove_gravity": config.remove_gravity,
        "gravity_check": gravity_status,
        "torque_enabled": status.torque_enabled,
        "command_fresh": status.command_fresh,
        "timeout_trip_age_s": status.timeout_trip_age_s,
        "timeout_last_fresh_age_s": status.timeout_last_fresh_age_s,
        "turnaround_p50_us": report.turnaround.p50_us,
        "turnaround_p99_us": report.turnaround.p99_us,
        "turnaround_max_us": report.turnaround.max_us,
        "turnaround_count": report.turnaround.count,
        "turnaround_cpu_p50_us": report.turnaround_cpu.p50_us,
        "turnaround_cpu_p99_us": report.turnaround_cpu.p99_us,
        "delivery_p50_us": report.delivery.p50_us,
        "delivery_p99_us": report.delivery.p99_us,
        "delivery_max_us": report.delivery.max_us,
        "guard_clipped": report.guard.clipped,
        "guard_rate_limited": report.guard.rate_limited,
        "last_error": status.last_error,
        "client_process_pid": client_pid,
    }
    for counters in (status.counters, process_counters):
        values.update({f.name: getattr(counters, f.name) for f in fields(counters)})
    return BridgeDiagnostics(level, message, {key: str(value) for key, value in values.items()})
