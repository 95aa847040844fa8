"""The FRI client's counters, status and diagnostics report."""
from __future__ import annotations

from dataclasses import dataclass, field

from ..histogram import MicrosecondSummary
from .torque_guard import TorqueGuardCounters


@dataclass
class FriClientCounters:
    received: int = 0
    replies_sent: int = 0
    bad_datagrams: int = 0
    framing_errors: int = 0  # FRI 2.7: wrong length field or CRC (also counted in bad_datagrams)
    counter_gaps: int = 0  # the robot's sequence counter skipped ahead (messages lost on the way)
    foreign_datagrams: int = 0
    duplicates: int = 0
    stale_skipped: int = 0
    reordered: int = 0
    send_errors: int = 0
    replies_over_period: int = 0  # sent more than one send period after the datagram arrived (kernel stamp)
    delivered_late: int = 0  # ... of which the datagram waited over half a period before this loop got it
    internal_errors: int = 0
    command_timeouts: int = 0
    commands_received: int = 0
    commands_rejected: int = 0
    session_drops: int = 0
    quality_drops: int = 0


@dataclass
class FriClientStatus:
    session_state: str = "NO_CONNECTION"
    quality: str = "NONE"
    safety_state: str = ""
    client_command_mode: str = ""
    send_period_ms: int = 0
    receive_multiplier: int = 1
    connected: bool = False
    command_fresh: bool = False
    # the command timeout's last trip, on the loop's clock (time.monotonic): the newest
    # command's age at the check that tripped it and at the check before (still fresh)
    timeout_trip_age_s: float = float("nan")
    timeout_last_fresh_age_s: float = float("nan")
    torque_enabled: bool = False
    torque_disabled_reason: str = "not yet checked"
    last_error: str = ""
    counters: FriClientCounters = field(default_factory=FriClientCounters)


@dataclass(frozen=True)
class FriClientReport:
    """A snapshot of everything the diagnostics show (picklable: it crosses processes)."""

    status: FriClientStatus
    turnaround: MicrosecondSummary
    turnaround_cpu: MicrosecondSummary  # CPU time of the loop within the turnaround
    delivery: MicrosecondSummary  # kernel receive time stamp -> the loop got the datagram
    guard: TorqueGuardCounters
