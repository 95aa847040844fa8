"""What the emulated robot reports: session state, connection quality, safety state and its counters."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class EmulatorCounters:
    monitoring_sent: int = 0
    monitoring_dropped: int = 0
    monitoring_duplicated: int = 0
    commands_received: int = 0
    commands_dropped: int = 0
    bad_commands: int = 0
    framing_errors: int = 0  # FRI 2.7: wrong length field or CRC (also counted in bad_commands)
    unknown_reflected: int = 0  # reflectedSequenceCounter of no recent monitoring message
    client_counter_stalls: int = 0  # the client's sequenceCounter repeated or went back
    monitoring_replies_after_switch: int = 0  # replies to a monitoring-state message arriving while commanding
    timely_replies: int = 0
    late_replies: int = 0
    missed_replies: int = 0
    superseded_replies: int = 0
    stale_torque_dropped: int = 0
    overruns: int = 0  # cycles started more than half a period late (simulated time fell behind)
    overlay_aborts: int = 0
    safety_stops: int = 0
    torque_clipped: int = 0


@dataclass
class EmulatorStatus:
    session_state: str = "IDLE"
    quality: str = "POOR"
    safety_state: str = "NORMAL_OPERATION"
    sequence_counter: int = 0
    stop_reason: str = ""
    last_error: str = ""
    counters: EmulatorCounters = field(default_factory=EmulatorCounters)
    state_history: list = field(default_factory=list)
